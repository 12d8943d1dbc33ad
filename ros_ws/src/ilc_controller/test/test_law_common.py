"""The laws' common interface: factory, the PD-type law unchanged, the current limit."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_controller.ilc import ILCSettings

from ilc_controller.laws.pd_type import PDTypeLaw
from ilc_controller.laws import LAWS, LAW_SETTINGS, default_model, make_law, settings_from_params
from ilc_model.pd_loop import closed_loop_lti
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3


def _trial(n: int = 500) -> dict:
    rng = np.random.default_rng(3)
    return {'e': 1e-3 * rng.standard_normal(n), 'u_fb': rng.standard_normal(n),
            'v': 0.01 * rng.standard_normal(n)}


def test_pd_type_law_is_pd_type_ilc_to_the_digit():
    s = ILCSettings(q_cutoff_hz=80.0)
    tr = _trial()
    du = np.linspace(0, 1, 500)
    law = make_law('pd_type', s, None, DT)
    np.testing.assert_array_equal(law.update(du, tr), PDTypeLaw(s, DT).update(du, tr))
    assert law.limit_active is False


@pytest.mark.parametrize('name', [n for n in LAWS if n not in ('model_free', 'constrained')])
def test_every_law_projects_onto_the_current_limit(name):
    plant = LinearFrictionPlant.rigid()
    model = default_model(name, plant, DT, 207.8, 4.10)
    settings = LAW_SETTINGS[name]()
    tr = _trial()
    free = make_law(name, settings, model, DT).update(np.zeros(500), tr)
    lim = 0.5 * float(np.max(np.abs(free)))
    law = make_law(name, settings, model, DT, current_limit_a=lim)
    out = law.update(np.zeros(500), tr)
    assert np.max(np.abs(out)) <= lim
    assert law.limit_active and law.limited_samples == int(np.count_nonzero(np.abs(free) > lim))
    np.testing.assert_array_equal(out, np.clip(free, -lim, lim))
    law2 = make_law(name, settings, model, DT, current_limit_a=10 * lim)
    law2.update(np.zeros(500), tr)
    assert not law2.limit_active


def test_constrained_law_optimises_within_the_limit_instead_of_clipping():
    """The constrained law's limit is a QP constraint: within it, and its optimum is not
    the clipped unconstrained step (which the other laws return).
    """
    # the feed-forward limit alone (the output map): the total current's is
    # test_constrained_total's
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    settings = LAW_SETTINGS['constrained']()
    tr = _trial()
    free = make_law('constrained', settings, model, DT).update(np.zeros(500), tr)
    lim = 0.5 * float(np.max(np.abs(free)))
    law = make_law('constrained', settings, model, DT, current_limit_a=lim)
    out = law.update(np.zeros(500), tr)
    assert np.max(np.abs(out)) <= lim and law.limit_active
    assert np.max(np.abs(out - np.clip(free, -lim, lim))) > 0.01 * lim
    e_clip = tr['e'] - model.forward(np.clip(free, -lim, lim))
    e_qp = tr['e'] - model.forward(out)
    assert np.linalg.norm(e_qp) < np.linalg.norm(e_clip)
    law2 = make_law('constrained', settings, model, DT, current_limit_a=10 * lim)
    law2.update(np.zeros(500), tr)
    assert not law2.limit_active


def test_model_free_projects_too():
    law = make_law('model_free', LAW_SETTINGS['model_free'](step_size=1e6), None, DT,
                   current_limit_a=1e-3)
    tr = _trial()
    law.excitation_input(np.zeros(500), tr)
    law.set_excitation({'e': tr['e'] * 0.5})
    assert np.max(np.abs(law.update(np.zeros(500), tr))) <= 1e-3 and law.limit_active


def test_factory_errors():
    with pytest.raises(ValueError, match='law must be one of'):
        make_law('pid', ILCSettings(), None, DT)
    with pytest.raises(ValueError, match='NormOptimalSettings'):
        make_law('norm_optimal', ILCSettings(), None, DT)
    with pytest.raises(ValueError, match='needs a design model'):
        make_law('gradient', LAW_SETTINGS['gradient'](), None, DT)
    with pytest.raises(ValueError, match='current_limit_a'):
        make_law('pd_type', ILCSettings(), None, DT, current_limit_a=0.0)
    plant = LinearFrictionPlant.rigid()
    with pytest.raises(ValueError, match='sample time'):
        make_law('gradient', LAW_SETTINGS['gradient'](),
                 default_model('gradient', plant, 2e-3, 207.8, 4.1), DT)
    assert math.isinf(make_law('pd_type', ILCSettings(), None, DT).current_limit_a)


def test_settings_from_params():
    params = {'kp': 1.0, 'kd_s': 0.0128, 'lead_samples': 1, 'learning_signal': 'feedback',
              'q_cutoff_hz': 0.0, 'q_order': 2, 'norm_optimal_error_weight': 5.0,
              'norm_optimal_change_weight': 2.0, 'norm_optimal_input_weight': 0.0,
              'norm_optimal_noise_min_gain': 0.2, 'norm_optimal_noise_band': 0.8,
              'norm_optimal_noise_onset': 10.0}
    assert settings_from_params('pd_type', params) == ILCSettings()
    s = settings_from_params('norm_optimal', params)
    assert (s.error_weight, s.change_weight) == (5.0, 2.0)
    assert (s.noise_min_gain, s.noise_band, s.noise_onset) == (0.2, 0.8, 10.0)
    params['norm_optimal_change_weight'] = 0.0
    with pytest.raises(ValueError, match='change_weight'):
        settings_from_params('norm_optimal', params)


@pytest.mark.parametrize('name', ['norm_optimal', 'gradient', 'inverse'])
def test_frequency_view_matches_the_lifted_iteration_mid_trial(name):
    """λ(ω) of law_convergence.law_frequency_gain against the law itself: a windowed
    37 Hz cosine through one update (e = −P Δu), gain read in the middle.
    """
    from ilc_controller.law_convergence import law_frequency_gain
    from ilc_model.pd_loop import closed_loop_lti
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    settings = LAW_SETTINGS[name](**({'error_weight': 1e8} if name == 'norm_optimal' else {}))
    law = make_law(name, settings, model, DT)
    n = 3000
    p = model.lifted(n)
    x = np.cos(2 * np.pi * 37.0 * np.arange(n) * DT) * np.hanning(n)
    y = law.update(x, {'e': -p @ x})
    lam = law_frequency_gain(law, model, [37.0])[0]
    mid = slice(1000, 2000)
    assert np.linalg.norm(y[mid]) / np.linalg.norm(x[mid]) == pytest.approx(abs(lam), rel=2e-3)


@pytest.mark.parametrize('n_h, n_x', [(1, 7), (5, 300), (300, 300), (900, 300), (2, 1)])
def test_causal_filter_is_the_direct_convolution(n_h, n_x):
    """causal_filter (numpy FFT) = the first len(x) samples of the direct sum."""
    from ilc_model.design_model import causal_filter
    rng = np.random.default_rng(n_h * 1000 + n_x)
    h, x = rng.standard_normal(n_h), rng.standard_normal(n_x)
    y = causal_filter(h, x)
    assert y.shape == x.shape
    np.testing.assert_allclose(y, np.convolve(h, x)[:n_x], rtol=0, atol=1e-12 * np.abs(y).max())
    assert not np.any(causal_filter(h, np.zeros(n_x)))
