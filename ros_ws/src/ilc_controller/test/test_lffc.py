"""MRAS-based LFFC: per-sample law by hand, settings, closed loop with the plant,
convergence of the parameters to the inverse model, the ILC's initial Δu.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_controller.laws.pd_type import PDTypeLaw
from ilc_controller.ilc import ILCSettings, pd_type_update
from ilc_controller.lffc import (LFFCSettings, MRASFeedforward, ideal_parameters,
                                 initial_delta_u_from_lffc)
from ilc_controller.metrics import trial_metrics
from ilc_controller.pd import PDController
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from trajectory_server.profiles import printer_profile

DT = 1e-3
PD = PDController(207.8, 4.10)
IDEAL = ideal_parameters(0.3, 5.7, 3.0, 0.5)  # m/km, d/km, dc/km, 0


def test_ideal_parameters_are_the_inverse_model():
    a, b, c, d = IDEAL
    assert a == pytest.approx(0.0526, abs=1e-4)
    assert b == pytest.approx(0.526, abs=1e-3)
    assert c == pytest.approx(0.0877, abs=1e-4)
    assert d == 0.0
    d_bias = ideal_parameters(0.3, 5.7, 3.0, 0.5, constant_force_n=2.0)[3]
    assert d_bias == pytest.approx(-2.0 / 5.7)


@pytest.mark.parametrize('field, value', [
    ('gain_acceleration', -1.0), ('gain_bias', math.nan), ('gain_velocity', math.inf),
    ('acceleration_scale_mps2', 0.0), ('velocity_scale_mps', -1.0), ('coulomb_slope_s_per_m', 0.0),
    ('initial_a_m', math.nan), ('gain_coulomb', 'fast'), ('gain_coulomb', True)])
def test_settings_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LFFCSettings(**{field: value})


def test_zoh_average_must_be_bool():
    with pytest.raises(ValueError, match='zoh_average'):
        LFFCSettings(zoh_average=1)


def test_zero_gains_are_allowed_and_freeze():
    lf = MRASFeedforward(LFFCSettings(0.0, 0.0, 0.0, 0.0, initial_a_m=0.05))
    lf.feedforward(1.0, 10.0)
    lf.adapt(3.0, DT)
    assert lf.parameters == (pytest.approx(0.05), 0.0, 0.0, 0.0)


def test_feedforward_and_adapt_by_hand():
    st = LFFCSettings(gain_acceleration=2.0, gain_velocity=3.0, gain_coulomb=4.0, gain_bias=5.0,
                      acceleration_scale_mps2=10.0, velocity_scale_mps=0.5,
                      coulomb_slope_s_per_m=1000.0,
                      initial_a_m=0.05, initial_b_m=0.4, initial_c_m=0.1, initial_d_m=-0.02)
    lf = MRASFeedforward(st)
    rd, rdd = 0.25, -4.0
    expected = 0.05 * rdd + 0.4 * rd + 0.1 * math.tanh(1000.0 * rd) - 0.02
    assert lf.feedforward(rd, rdd) == pytest.approx(expected, rel=1e-14)
    u_fb, dt = 0.3, 2e-3
    lf.adapt(u_fb, dt)
    # normalised θ = (a·10, b·0.5, c, d), φ = (rdd/10, rd/0.5, tanh, 1): θ += dt γ φ u_fb
    th = np.array([0.5, 0.2, 0.1, -0.02]) + dt * u_fb * np.array(
        [2.0 * rdd / 10.0, 3.0 * rd / 0.5, 4.0 * math.tanh(1000.0 * rd), 5.0])
    np.testing.assert_allclose(lf.normalized_parameters, th, rtol=1e-14)
    np.testing.assert_allclose(lf.parameters, th / np.array([10.0, 0.5, 1.0, 1.0]), rtol=1e-14)
    lf.reset_parameters()
    np.testing.assert_allclose(lf.parameters, (0.05, 0.4, 0.1, -0.02), rtol=1e-14)
    lf.set_parameters(*IDEAL)
    np.testing.assert_allclose(lf.parameters, IDEAL, rtol=1e-14)
    with pytest.raises(ValueError, match='b_m'):
        lf.set_parameters(0.0, math.nan, 0.0, 0.0)


def test_sign_convention_lagging_slider_raises_the_parameters():
    lf = MRASFeedforward()
    lf.feedforward(0.5, 5.0)   # moving and accelerating along +x
    lf.adapt(0.2, DT)          # u_fb > 0: the slider lags, the feed-forward is too small
    assert all(p > 0.0 for p in lf.parameters)


def test_reference_inputs_are_hold_interval_averages():
    lf = MRASFeedforward()
    r = np.array([0.0, 1.0, 3.0, 6.0])
    rd = np.array([0.5, 1.5, 2.5, 3.0])
    rdd = np.array([1.0, 1.0, 0.5, 0.0])
    v, a = lf.reference_inputs(r, rd, rdd, 0.5)
    np.testing.assert_allclose(v, [2.0, 4.0, 6.0, 3.0])
    np.testing.assert_allclose(a, [2.0, 2.0, 1.0, 0.0])
    v, a = MRASFeedforward(LFFCSettings(zoh_average=False)).reference_inputs(r, rd, rdd, 0.5)
    np.testing.assert_array_equal(v, rd)
    np.testing.assert_array_equal(a, rdd)


def test_closed_loop_signals_with_lffc():
    ref = printer_profile(dt=DT, duration_s=1.5)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT)
    lf = MRASFeedforward()
    du = np.full(ref.n, 0.01)
    tr = simulate_closed_loop(sim, ref, PD, du, lffc=lf)
    for key in ('u_lffc', 'lffc_a_m', 'lffc_b_m', 'lffc_c_m', 'lffc_d_m'):
        assert tr[key].shape == (ref.n,)
    # pd_controller's LFFC trial: u = u_fb + u_lffc, the Δu of the trial is not applied
    np.testing.assert_array_equal(tr['u_ff'], tr['u_lffc'])
    np.testing.assert_allclose(tr['u'], tr['u_fb'] + tr['u_ff'], rtol=0, atol=1e-15)
    assert tr['lffc_a_m'][0] == 0.0                       # parameters used at sample 0
    assert tr['lffc_a_m'][-1] != 0.0 and lf.parameters[0] != 0.0
    # u_lffc is the feed-forward law with the recorded parameters and averaged regressors
    rd_ff, rdd_ff = lf.reference_inputs(ref.position, ref.velocity, ref.acceleration, DT)
    expected = (tr['lffc_a_m'] * rdd_ff + tr['lffc_b_m'] * rd_ff
                + tr['lffc_c_m'] * np.tanh(1000.0 * rd_ff) + tr['lffc_d_m'])
    np.testing.assert_allclose(tr['u_lffc'], expected, rtol=1e-12, atol=1e-15)
    # without the LFFC: unchanged behaviour, no extra keys
    plain = simulate_closed_loop(sim, ref, PD, du)
    assert set(plain) == {'t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u'}
    np.testing.assert_array_equal(plain['u_ff'], du)


def test_lffc_trial_ignores_the_delta_u_as_the_node_does():
    """The drift of the old numpy twin (u = u_fb + u_lffc + Δu in an LFFC trial, while
    pd_controller applies u_fb + u_lffc): a trial with a real Δu must be the very
    trial with none, sample for sample (fresh LFFC each, the same noise seed).
    """
    ref = printer_profile(dt=DT, duration_s=1.5)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT, noise_std_m=1e-6, noise_seed=4)
    with_du = simulate_closed_loop(sim, ref, PD, np.full(ref.n, 0.05), trial=1,
                                   lffc=MRASFeedforward())
    without = simulate_closed_loop(sim, ref, PD, None, trial=1, lffc=MRASFeedforward())
    assert list(with_du) == list(without)
    for name, values in without.items():
        np.testing.assert_array_equal(with_du[name], values, err_msg=name)
    assert np.max(np.abs(without['u_lffc'])) > 0.05   # a real LFFC trial


def _learn(plant: LinearFrictionPlant, settings: LFFCSettings, trials: int, duration_s: float,
           disturbance: Disturbance | None = None):
    ref = printer_profile(dt=DT, duration_s=duration_s)
    sim = SliderSimulation(plant, DT, disturbance=disturbance)
    lf = MRASFeedforward(settings)
    peaks, trial = [], None
    for k in range(trials):
        trial = simulate_closed_loop(sim, ref, PD, None, trial=k, lffc=lf)
        peaks.append(trial_metrics(trial['r'], trial['y']).max_abs_error_m)
    return lf, np.array(peaks), trial


def test_linear_plant_parameters_converge_to_the_linear_ideal_values():
    """Dc = 0, no disturbance: (a, b, c, d) -> (m/km, d/km, 0, 0)."""
    plant = LinearFrictionPlant.rigid(RigidParams(coulomb_friction_n=0.0))
    lf, peaks, _ = _learn(plant, LFFCSettings(30.0, 30.0, 30.0, 30.0), trials=8, duration_s=3.0)
    a, b, c, d = lf.parameters
    assert a == pytest.approx(IDEAL[0], rel=1e-3)   # 0.002 % here
    assert b == pytest.approx(IDEAL[1], rel=1e-3)   # 0.02 %
    assert abs(c) < 5e-4 and abs(d) < 1e-4
    assert peaks[-1] < 2e-6 < 1e-3 < peaks[0]


def test_rigid_plant_parameters_converge_to_m_d_dc_over_km():
    plant = LinearFrictionPlant.rigid()
    lf, peaks, _ = _learn(plant, LFFCSettings(30.0, 30.0, 30.0, 30.0), trials=8, duration_s=3.0)
    a, b, c, d = lf.parameters
    assert a == pytest.approx(IDEAL[0], rel=2e-3)   # 0.01 % here
    assert b == pytest.approx(IDEAL[1], rel=2e-3)   # 0.01 %
    assert c == pytest.approx(IDEAL[2], rel=1e-2)   # 0.2 %
    assert abs(d) < 1e-3
    assert peaks[-1] < 5e-6


def test_sampled_regressors_bias_the_parameters():
    """Without the hold-interval averages the feed-forward lags half a sample."""
    plant = LinearFrictionPlant.rigid(RigidParams(coulomb_friction_n=0.0))
    lf, peaks, _ = _learn(plant, LFFCSettings(30.0, 30.0, 30.0, 30.0, zoh_average=False),
                          trials=8, duration_s=3.0)
    assert lf.parameters[1] < 0.97 * IDEAL[1]
    assert peaks[-1] > 5e-6


def test_default_experiment_reaches_the_papers_3mm_in_one_trial():
    """Rigid plant, 1 kHz, 10 s printer profile, 2 N from 8 s, PD 207.8/4.10, default
    gains, parameters carried over: 2.5e-3 m in trial 0, 1.0e-3 m in trial 1.
    """
    lf, peaks, trial = _learn(LinearFrictionPlant.rigid(), LFFCSettings(), trials=2,
                              duration_s=10.0, disturbance=Disturbance(2.0, 8.0))
    assert peaks[0] < 3e-3 and peaks[1] < 1.5e-3
    a, b, c, d = lf.parameters
    assert a == pytest.approx(IDEAL[0], rel=0.02)
    assert b == pytest.approx(IDEAL[1], rel=0.02)
    assert c == pytest.approx(IDEAL[2], rel=0.1)
    assert d == pytest.approx(-2.0 / 5.7, rel=0.05)  # the bias learned the disturbance
    # before the disturbance the bias averages out near 0
    assert abs(np.mean(trial['lffc_d_m'][:8000])) < 0.05


def test_initial_delta_u_from_an_lffc_trial():
    ref = printer_profile(dt=DT, duration_s=3.0)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT)
    lf = MRASFeedforward()
    for k in range(2):
        tr = simulate_closed_loop(sim, ref, PD, None, trial=k, lffc=lf)
    lffc_peak = trial_metrics(tr['r'], tr['y']).max_abs_error_m
    du = initial_delta_u_from_lffc(tr)
    np.testing.assert_array_equal(du, tr['u_ff'])
    du[0] += 1.0
    assert tr['u_ff'][0] != du[0]  # a copy
    st = ILCSettings()
    stepped = initial_delta_u_from_lffc(tr, st, DT)
    np.testing.assert_allclose(stepped, pd_type_update(tr['u_ff'], tr['u_fb'], DT, st), rtol=1e-14)
    with pytest.raises(ValueError, match='dt'):
        initial_delta_u_from_lffc(tr, st)
    # the ILC started from it: no worse than the LFFC at once, then better
    du = initial_delta_u_from_lffc(tr)
    ilc = PDTypeLaw(st, DT)
    peaks = []
    for k in range(4):
        t = simulate_closed_loop(sim, ref, PD, du, trial=k)
        peaks.append(trial_metrics(t['r'], t['y']).max_abs_error_m)
        du = ilc.update(du, t)
    assert peaks[0] < 1.5 * lffc_peak
    assert peaks[-1] < 0.2 * lffc_peak
