"""Noise floor of the learning laws: the frequency-domain prediction (noise_floor)
against a linear offline loop e_k = d − P Δu_k − n_k on the design model.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ilc_controller.laws import (GradientSettings, InverseSettings, ModelFreeSettings,
                                 NormOptimalSettings, make_law)
from ilc_model.pd_loop import closed_loop_lti
from ilc_controller.noise_floor import NoiseFloor, predict_noise_floor
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3
KP, KD = 207.8, 4.10
SIGMA = 1e-6
N = 2000


@pytest.fixture(scope='module')
def model():
    return closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)


def _errors(law, model, noise: bool, iterations: int, seed: int = 3) -> np.ndarray:
    """Measured errors [m] of ``iterations`` trials of the offline loop (rows)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    d = 1e-3 * np.sin(2 * np.pi * 0.7 * t) ** 3 + 2e-4 * np.sin(2 * np.pi * 3.0 * t)
    du = np.zeros(N)
    out = np.empty((iterations, N))
    for k in range(iterations):
        e = d - model.forward(du) - (SIGMA * rng.standard_normal(N) if noise else 0.0)
        out[k] = e
        du = law.update(du, {'e': e})
    return out


def _simulate(name, settings, model, iterations: int = 50,
              last: int = 20) -> tuple[float, float]:
    """(RMS of e, RMS of the part of e the noise caused: e − e of the same loop without
    noise) [m] over the last ``last`` of ``iterations`` trials.
    """
    noisy = _errors(make_law(name, settings, model, DT), model, True, iterations)[-last:]
    clean = _errors(make_law(name, settings, model, DT), model, False, iterations)[-last:]
    return (math.sqrt(float(np.mean(noisy ** 2))),
            math.sqrt(float(np.mean((noisy - clean) ** 2))))


CASES = {
    'norm_optimal (fixed gain)': ('norm_optimal', NormOptimalSettings(noise_min_gain=1.0)),
    'norm_optimal (default)': ('norm_optimal', NormOptimalSettings()),
    'gradient': ('gradient', GradientSettings()),
    'inverse': ('inverse', InverseSettings()),
}


@pytest.mark.parametrize('case', list(CASES))
def test_prediction_agrees_with_the_offline_loop(model, case):
    name, settings = CASES[case]
    law = make_law(name, settings, model, DT)
    pred = predict_noise_floor(law, model, SIGMA, N)
    total, sim = _simulate(name, settings, model)
    assert isinstance(pred, NoiseFloor) and pred.law == name
    assert pred.rms_m == pytest.approx(pred.ratio * SIGMA)
    assert sim == pytest.approx(pred.rms_m, rel=0.10)
    # the learned share (excess over σ²) as well, where there is one to compare
    excess_pred, excess_sim = pred.ratio ** 2 - 1.0, (sim / SIGMA) ** 2 - 1.0
    if excess_pred > 0.1:
        assert excess_sim == pytest.approx(excess_pred, rel=0.2)


def test_full_gain_norm_optimal_learns_the_noise_and_the_default_does_not(model):
    old = make_law('norm_optimal', NormOptimalSettings(noise_min_gain=1.0), model, DT)
    new = make_law('norm_optimal', NormOptimalSettings(), model, DT)
    p_old = predict_noise_floor(old, model, SIGMA, N)
    p_new = predict_noise_floor(new, model, SIGMA, N)
    assert p_old.ratio > 1.15 and p_new.ratio <= 1.2
    total, _ = _simulate('norm_optimal', NormOptimalSettings(), model)
    assert total <= 1.2 * SIGMA
    # this exact-model loop learns little even at full gain (1.18 σ): the default
    # is well below that
    assert p_new.ratio < 1.05 and total < 1.1 * SIGMA


def test_a_fixed_scalar_gain_gives_two_over_two_minus_gamma(model):
    """The inverse law without a Q-filter on a model whose inverse is exact below Nyquist
    (ZPETC off: zero_radius 1): X = γ, so S_e/σ² = 2/(2 − γ) where P P̂⁻¹ = 1.
    """
    from ilc_controller.noise_floor import noise_floor_spectrum
    law = make_law('inverse', InverseSettings(gain=0.5, q_cutoff_hz=0.0, zero_radius=1.0),
                   model, DT)
    f, s_e = noise_floor_spectrum(law, model, N)
    low = f < 50.0
    assert np.allclose(s_e[low], 2.0 / 1.5, rtol=1e-6)


def test_model_free_and_ltv_are_refused(model):
    law = make_law('model_free', ModelFreeSettings(), None, DT)
    with pytest.raises(ValueError, match='not predicted'):
        predict_noise_floor(law, model, SIGMA, N)
    ltv = dataclasses.replace(model, a=np.broadcast_to(model.a, (N,) + model.a.shape),
                              b=np.broadcast_to(model.b, (N, model.n_states)),
                              c=np.broadcast_to(model.c, (N, model.n_states)), d=np.zeros(N))
    law = make_law('gradient', GradientSettings(), model, DT)
    with pytest.raises(ValueError, match='LTI'):
        predict_noise_floor(law, ltv, SIGMA, N)
    with pytest.raises(ValueError, match='sigma_m'):
        predict_noise_floor(law, model, -1.0, N)


def test_pd_type_learning_from_the_error_and_the_build_up(model):
    """pd_type on e (kp = 0.9/|P(0)|, kd = 0.02 s·kp, one-sample lead, 100 Hz Q-filter):
    |λ| reaches 0.98 near 31 Hz, so the learned noise builds up over ~60 trials; the
    prediction in trials 100..119 agrees with the offline loop, the stationary one is
    larger, and in trials 20..39 the learned share agrees within 12 %.
    """
    from ilc_controller.ilc import ILCSettings
    kp = 0.9 / abs(model.frequency_response(np.array([0.0]))[0])
    settings = ILCSettings(kp=kp, kd_s=0.02 * kp, lead_samples=1, learning_signal='error',
                           q_cutoff_hz=100.0)
    law = make_law('pd_type', settings, None, DT)
    stationary = predict_noise_floor(law, model, SIGMA, N)
    # trial k holds k updates' noise: trials 100..119 of the loop
    window = [predict_noise_floor(law, model, SIGMA, N, iterations=k).ratio ** 2
              for k in range(100, 120)]
    predicted = SIGMA * math.sqrt(float(np.mean(window)))
    assert stationary.ratio > 1.1 and predicted < stationary.rms_m
    _, sim = _simulate('pd_type', settings, model, iterations=120)
    assert sim == pytest.approx(predicted, rel=0.10)
    # still building up in trials 20..39: the learned share there
    early = [predict_noise_floor(law, model, SIGMA, N, iterations=k).ratio ** 2 - 1.0
             for k in range(20, 40)]
    _, sim_early = _simulate('pd_type', settings, model, iterations=40)
    assert (sim_early / SIGMA) ** 2 - 1.0 == pytest.approx(float(np.mean(early)), rel=0.12)
    assert predict_noise_floor(law, model, SIGMA, N, iterations=0).ratio == 1.0
    fb = make_law('pd_type', ILCSettings(), None, DT)
    with pytest.raises(ValueError, match='pd_gains'):
        predict_noise_floor(fb, model, SIGMA, N)
    assert predict_noise_floor(fb, model, SIGMA, N, pd_gains=(KP, KD)).ratio >= 1.0
