"""Model-free ILC: the time-reversal estimate of Pᵀe from an excitation trial equals
the model's adjoint on a linear plant, and the protocol refuses misuse.
"""
from __future__ import annotations

import numpy as np
import pytest

from ilc_controller.laws import ModelFreeILC, ModelFreeSettings
from ilc_model.pd_loop import closed_loop_lti
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3


def test_excitation_estimate_equals_the_adjoint_on_an_lti_plant():
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    n = 800
    t = np.arange(n) * DT
    d = 1e-3 * np.sin(2 * np.pi * 1.5 * t)
    law = ModelFreeILC(ModelFreeSettings(step_size=1e4, excitation_a=0.05), DT)
    du = np.zeros(n)
    norms = []
    for _ in range(6):
        e = d - model.forward(du)
        norms.append(np.linalg.norm(e))
        exc = law.excitation_input(du, {'e': e})
        law.set_excitation({'e': d - model.forward(exc)})      # the extra trial
        new = law.update(du, {'e': e})
        expected = du + 1e4 * model.adjoint(e)
        np.testing.assert_allclose(new, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))
        du = new
    assert np.all(np.diff(norms) < 0.0)


def test_update_without_excitation_is_refused():
    law = ModelFreeILC(ModelFreeSettings(), DT)
    e = np.ones(10)
    with pytest.raises(ValueError, match='excitation'):
        law.update(np.zeros(10), {'e': e})
    with pytest.raises(ValueError, match='pending'):
        law.set_excitation({'e': e})
    law.excitation_input(np.zeros(10), {'e': e})
    law.set_excitation({'e': e})
    with pytest.raises(ValueError, match='another trial'):
        law.update(np.zeros(10), {'e': 2 * e})


@pytest.mark.parametrize('kwargs, field', [({'step_size': 0.0}, 'step_size'),
                                           ({'excitation_a': -1.0}, 'excitation_a')])
def test_bad_settings(kwargs, field):
    with pytest.raises(ValueError, match=f'ModelFreeSettings.{field}'):
        ModelFreeSettings(**kwargs)
