"""Norm-optimal ILC: the O(N) Riccati two-pass solution against the dense lifted one,
monotonic error decrease for the exact model, and the LTV model along a trial.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_model.design_model import DesignModel
from ilc_model.pd_loop import FrictionLinearisation, closed_loop_lti, closed_loop_ltv
from ilc_controller.laws import NormOptimalILC, NormOptimalSettings, make_law
from ilc_controller.laws.riccati import StationaryRiccati, norm_optimal_step
from ilc_testing.law_helpers import exact_model_norms
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3
KP, KD = 207.8, 4.10


def _dense(model: DesignModel, e, u, q, s, r):
    p = model.lifted(e.size)
    return np.linalg.solve(q * p.T @ p + (s + r) * np.eye(e.size), q * p.T @ e - r * u)


def _data(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.standard_normal(n) * 1e-4, rng.standard_normal(n) * 0.1


def _velocity(n: int, seed: int = 2) -> np.ndarray:
    """Moves and dwells (at rest v = 0: the friction's full slope 500 N·s/m)."""
    rng = np.random.default_rng(seed)
    v = 0.05 * np.sin(np.arange(n) * 0.03)
    v[rng.random(n) < 0.3] = 0.0
    v[n // 3: n // 2] = 1e-3 * np.linspace(-1, 1, n // 2 - n // 3)   # partial slopes
    return v


@pytest.mark.parametrize('weights', [(1e10, 1.0, 0.0), (1e8, 1.0, 0.1), (1e6, 3.0, 0.0)])
@pytest.mark.parametrize('plant', ['rigid', 'flexible'])
def test_lti_equals_dense_at_n200(weights, plant):
    model = closed_loop_lti(getattr(LinearFrictionPlant, plant)(), DT, KP, KD)
    e, u = _data(200)
    ref = _dense(model, e, u, *weights)
    got = norm_optimal_step(model, e, u, *weights)
    assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_lti_stationary_head_equals_dense():
    """N much longer than the Riccati transient: the head runs as LTI filters."""
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)
    st = StationaryRiccati(model, 1e10, 1.0, 0.0)
    assert st.stationary and st.tail_k.shape[0] < 300
    e, u = _data(1500)
    ref = _dense(model, e, u, 1e10, 1.0, 0.0)
    got = norm_optimal_step(model, e, u, 1e10, 1.0, 0.0, st)
    assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize('plant', ['rigid', 'flexible'])
def test_ltv_equals_dense_at_n200(plant):
    model = closed_loop_ltv(getattr(LinearFrictionPlant, plant)(), DT, KP, KD, _velocity(200))
    assert model.ltv and len({m.tobytes() for m in model.a}) > 10
    e, u = _data(200)
    for weights in ((1e10, 1.0, 0.0), (1e8, 1.0, 0.1)):
        ref = _dense(model, e, u, *weights)
        got = norm_optimal_step(model, e, u, *weights)
        assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_ltv_damping_follows_the_friction_slope():
    plant = LinearFrictionPlant.rigid()
    at_rest = closed_loop_ltv(plant, DT, KP, KD, np.zeros(3))
    moving = closed_loop_ltv(plant, DT, KP, KD, np.full(3, 0.1))
    lti = closed_loop_lti(plant, DT, KP, KD)
    np.testing.assert_allclose(moving.a[0], lti.a, rtol=0, atol=1e-14)   # sech²(100) = 0
    assert not np.allclose(at_rest.a[0], lti.a, atol=1e-3)               # 500 N·s/m extra


@pytest.mark.parametrize('kind', ['lti', 'ltv'])
def test_error_norm_falls_every_iteration_for_the_exact_model(kind):
    plant = LinearFrictionPlant.rigid()
    n = 600
    model = (closed_loop_lti(plant, DT, KP, KD) if kind == 'lti'
             else closed_loop_ltv(plant, DT, KP, KD, _velocity(n)))
    law = NormOptimalILC(NormOptimalSettings(1e9, 1.0, 0.0), model, DT)
    t = np.arange(n) * DT
    d = 1e-3 * np.sin(2 * np.pi * 2 * t) * (t > 0.05)     # error with Δu = 0 [m]
    norms, _ = exact_model_norms(law, model, d, 8)
    assert np.all(np.diff(norms) < 0.0), norms
    assert norms[-1] < 0.05 * norms[0]


def test_ltv_law_rebuilds_the_model_from_each_trial():
    plant = LinearFrictionPlant.rigid()
    src = FrictionLinearisation(plant, DT, KP, KD)
    law = make_law('norm_optimal', NormOptimalSettings(), src, DT)
    e, _ = _data(300)
    a = law.update(np.zeros(300), {'e': e, 'v': np.zeros(300)})
    b = law.update(np.zeros(300), {'e': e, 'v': np.full(300, 0.1)})
    assert not np.allclose(a, b)
    lti = make_law('norm_optimal', NormOptimalSettings(), closed_loop_lti(plant, DT, KP, KD), DT)
    np.testing.assert_allclose(b, lti.update(np.zeros(300), {'e': e}), rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="'v'"):
        law.update(np.zeros(300), {'e': e})


@pytest.mark.parametrize('field, value', [('error_weight', 0.0), ('change_weight', -1.0),
                                          ('input_weight', -1e-3), ('error_weight', np.inf),
                                          ('change_weight', 'x'), ('noise_min_gain', 0.0),
                                          ('noise_min_gain', 1.5), ('noise_band', 0.0),
                                          ('noise_band', 1.0), ('noise_onset', 0.5)])
def test_bad_weights_name_the_field(field, value):
    with pytest.raises(ValueError, match=f'NormOptimalSettings.{field}'):
        NormOptimalSettings(**{field: value})


SIGMA = 1e-6


def _noisy_loop(law, model, d: np.ndarray, iterations: int, sigma: float,
                seed: int = 5) -> list[float]:
    """RMS [m] of the measured error e_k = d − P Δu_k − n_k, k = 0 .. iterations−1."""
    rng = np.random.default_rng(seed)
    du = np.zeros(d.size)
    rms = []
    for _ in range(iterations):
        e = d - model.forward(du) - sigma * rng.standard_normal(d.size)
        rms.append(float(np.sqrt(np.mean(e ** 2))))
        du = law.update(du, {'e': e})
    return rms


def _smooth_error(n: int) -> np.ndarray:
    t = np.arange(n) * DT
    return 1e-3 * np.sin(2 * np.pi * 0.7 * t) ** 3 + 2e-4 * np.sin(2 * np.pi * 3.0 * t)


def test_noise_free_learning_is_unchanged_by_the_shrinkage():
    """No noise: what did not repeat is only rounding, G = 1: the default law and the
    fixed full step give the same Δu.
    """
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)
    d = _smooth_error(2000)
    full = NormOptimalILC(NormOptimalSettings(noise_min_gain=1.0), model, DT)
    shrunk = NormOptimalILC(NormOptimalSettings(), model, DT)
    du_full, du_shrunk = np.zeros(d.size), np.zeros(d.size)
    for _ in range(6):
        du_full = full.update(du_full, {'e': d - model.forward(du_full)})
        du_shrunk = shrunk.update(du_shrunk, {'e': d - model.forward(du_shrunk)})
    assert shrunk.noise.noise_std_m < 1e-15
    np.testing.assert_allclose(du_shrunk, du_full, rtol=0, atol=1e-9 * np.max(np.abs(du_full)))


def test_noisy_learning_reaches_the_floor_within_five_iterations():
    """σ = 1 µm on the exact model: the fixed full step learns the noise (RMS ≈ 1.18 σ
    for this loop); the default shrinkage reaches <= 1.2 σ by the fifth update and
    ends near σ; its noise estimate is σ within 10 %.
    """
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)
    d = _smooth_error(2000)
    full = _noisy_loop(NormOptimalILC(NormOptimalSettings(noise_min_gain=1.0), model, DT),
                       model, d, 20, SIGMA)
    law = NormOptimalILC(NormOptimalSettings(), model, DT)
    shrunk = _noisy_loop(law, model, d, 20, SIGMA)
    assert min(full[5:]) > 1.1 * SIGMA
    assert max(shrunk[5:]) <= 1.2 * SIGMA and np.mean(shrunk[-10:]) < 1.06 * SIGMA
    assert law.noise.noise_std_m == pytest.approx(SIGMA, rel=0.10)
    assert 0.1 <= law.noise.mean_gain < 0.3


def test_a_delta_u_the_law_did_not_return_gets_the_full_step():
    """The estimate needs consecutive trials: another Δu (a restored one, the unit
    vectors of a lifted analysis) gives G = 1, so analyze_law sees the full-gain law.
    """
    from ilc_controller.law_convergence import lifted_law_matrix
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)
    rng = np.random.default_rng(0)
    e1, e2 = 1e-6 * rng.standard_normal((2, 400))
    law = NormOptimalILC(NormOptimalSettings(), model, DT)
    full = NormOptimalILC(NormOptimalSettings(noise_min_gain=1.0), model, DT)
    du1 = law.update(np.zeros(400), {'e': e1})
    law.update(du1, {'e': e2})
    assert law.noise.mean_gain < 0.9                     # consecutive: shrunk
    other = du1 + 1e-6
    np.testing.assert_array_equal(law.update(other, {'e': e2}), full.update(other, {'e': e2}))
    assert math.isnan(law.noise.noise_std_m) and law.noise.mean_gain == 1.0
    p = model.lifted(80)
    fresh = NormOptimalILC(NormOptimalSettings(), model, DT)
    np.testing.assert_array_equal(lifted_law_matrix(fresh, p), lifted_law_matrix(full, p))


def test_far_above_the_floor_the_model_error_is_not_taken_for_noise():
    """Design: the rigid loop; plant: the flexible one. Noise-free, the innovation is
    the model's error (σ̂ > 0), but the error stays far above it (RMS > noise_onset σ̂):
    every step is the full one, Δu as without shrinkage.
    """
    design = closed_loop_lti(LinearFrictionPlant.rigid(), DT, KP, KD)
    plant = closed_loop_lti(LinearFrictionPlant.flexible(), DT, KP, KD)
    d = _smooth_error(2000)
    full = NormOptimalILC(NormOptimalSettings(noise_min_gain=1.0), design, DT)
    law = NormOptimalILC(NormOptimalSettings(), design, DT)
    du_full, du = np.zeros(d.size), np.zeros(d.size)
    for _ in range(4):
        du_full = full.update(du_full, {'e': d - plant.forward(du_full)})
        du = law.update(du, {'e': d - plant.forward(du)})
        np.testing.assert_array_equal(du, du_full)
    assert law.noise.noise_std_m > 0.0 and law.noise.mean_gain == 1.0
