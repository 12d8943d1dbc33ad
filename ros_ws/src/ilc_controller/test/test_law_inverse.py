"""Inverse-model ILC: the stable (ZPETC) inverse against the model, and learning on
the exact model with the zero-phase Q-filter.
"""
from __future__ import annotations

import numpy as np
import pytest

from ilc_model.design_model import DesignModel
from ilc_controller.laws import InverseILC, InverseSettings
from ilc_model.pd_loop import closed_loop_lti
from ilc_controller.laws.inverse import StableInverse
from ilc_testing.law_helpers import exact_model_norms
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3


def _second_order(zero: float) -> DesignModel:
    """y_n+1 − 1.6 y_n + 0.68 y_n−1 = 0.1 (u_n − zero·u_n−1): a zero at ``zero``."""
    a = np.array([[1.6, -0.68], [1.0, 0.0]])
    return DesignModel(a, [1.0, 0.0], [0.1, -0.1 * zero], 0.0, DT, name='test model')


def test_minimum_phase_inverse_is_exact_up_to_the_end():
    model = _second_order(0.5)
    inv = StableInverse(model, zero_radius=0.9)
    assert inv.zeros_zpetc.size == 0 and inv.advance == 1
    u = np.sin(np.arange(300) * 0.05)
    back = inv.apply(model.forward(u))
    np.testing.assert_allclose(back[:-1], u[:-1], rtol=0, atol=1e-10)


def test_zpetc_has_zero_phase_and_unit_dc_gain():
    model = _second_order(-1.2)             # non-minimum phase zero, by ZPETC on request
    inv = StableInverse(model, zero_radius=0.9, nmp_method='zpetc')
    assert inv.zeros_zpetc.size == 1
    n = 4000
    x = np.zeros(n)
    x[n // 2] = 1.0
    k = inv.apply(model.forward(x))       # impulse response of P·P̂⁻¹ around n/2
    seg = k[n // 2 - 50: n // 2 + 51]
    np.testing.assert_allclose(seg, seg[::-1], atol=1e-12)   # symmetric = zero phase
    assert np.sum(k) == pytest.approx(1.0, abs=1e-9)         # DC gain 1


def test_learning_on_the_exact_rigid_model_converges_monotonically():
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    law = InverseILC(InverseSettings(gain=0.8, q_cutoff_hz=100.0), model, DT)
    assert law.inverse.zeros_zpetc.size == 1         # the ZOH zero near −1
    n = 2000
    t = np.arange(n) * DT
    d = 1e-3 * (1 - np.cos(2 * np.pi * 2 * t)) * (t < 1.5)
    norms, _ = exact_model_norms(law, model, d, 10)
    assert np.all(np.diff(norms) < 0.0), norms
    assert norms[-1] < 0.01 * norms[0]


@pytest.mark.parametrize('kwargs, field', [({'gain': 2.0}, 'gain'), ({'gain': 0.0}, 'gain'),
                                           ({'zero_radius': 0.0}, 'zero_radius'),
                                           ({'q_cutoff_hz': -1.0}, 'q_cutoff_hz'),
                                           ({'q_order': 0}, 'q_order')])
def test_bad_settings(kwargs, field):
    with pytest.raises(ValueError, match=f'InverseSettings.{field}'):
        InverseSettings(**kwargs)


def test_q_cutoff_above_nyquist_is_refused():
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    with pytest.raises(ValueError, match='Nyquist'):
        InverseILC(InverseSettings(q_cutoff_hz=600.0), model, DT)
