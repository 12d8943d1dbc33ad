"""Trial figures by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilc_controller.metrics import TrialMetrics, trial_metrics


def test_metrics_by_hand():
    r = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 1.5, 1.0, 3.0])  # e = 0, -0.5, 1, 0
    m = trial_metrics(r, y)
    assert isinstance(m, TrialMetrics)
    assert m.max_abs_error_m == 1.0
    assert m.sum_abs_error_m == 1.5
    assert m.rms_error_m == pytest.approx(math.sqrt((0.25 + 1.0) / 4))


def test_metrics_errors():
    with pytest.raises(ValueError):
        trial_metrics(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError):
        trial_metrics(np.zeros(0), np.zeros(0))


def test_start_split_by_hand():
    from ilc_controller.metrics import START_WINDOW_S, StartSplit, start_split
    r = np.zeros(6)
    y = np.array([0.0, -0.3, 0.1, 0.2, -0.05, 0.0])  # e = 0, 0.3, -0.1, -0.2, 0.05, 0
    s = start_split(r, y, dt=0.1, window_s=0.25)  # start: t = 0, 0.1, 0.2
    assert isinstance(s, StartSplit) and s.window_s == 0.25
    assert s.max_abs_error_start_m == pytest.approx(0.3)
    assert s.max_abs_error_rest_m == pytest.approx(0.2)
    assert s.rms_error_rest_m == pytest.approx(math.sqrt((0.04 + 0.0025) / 3))
    whole = start_split(r, y, dt=0.1, window_s=1.0)
    assert whole.max_abs_error_start_m == pytest.approx(0.3)
    assert math.isnan(whole.max_abs_error_rest_m)
    assert START_WINDOW_S == 0.2
    with pytest.raises(ValueError, match='window_s'):
        start_split(r, y, dt=0.1, window_s=0.0)
    with pytest.raises(ValueError, match='dt'):
        start_split(r, y, dt=math.nan)


def test_start_split_separates_the_unlearnable_start_of_a_sinusoid():
    """Sinusoid 0.05 m, 2 Hz without fade-in: after 10 ILC iterations the whole max|e|
    is in the first 0.2 s and the rest is learned; faded in, nothing is left at the start.
    """
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.laws.pd_type import PDTypeLaw
    from ilc_controller.metrics import start_split
    from ilc_controller.pd import PDController
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_model.slider import LinearFrictionPlant
    from ilc_model.simulation import SliderSimulation
    from trajectory_server.profiles import sinusoid_profile
    dt = 1e-3
    out = {}
    for fade in (0.0, 0.5):
        ref = sinusoid_profile(dt, 2.0, 0.05, 2.0, fade_in_s=fade)
        sim = SliderSimulation(LinearFrictionPlant.rigid(), dt)
        pd = PDController(207.8, 4.10)
        ilc = PDTypeLaw(ILCSettings(kp=1.0, kd_s=0.0128, lead_samples=1), dt)
        du = np.zeros(ref.n)
        for k in range(11):
            trial = simulate_closed_loop(sim, ref, pd, du, trial=k)
            du = ilc.update(du, trial)
        out[fade] = start_split(trial['r'], trial['y'], dt)
    raw, faded = out[0.0], out[0.5]
    assert raw.max_abs_error_start_m > 3e-3  # the unlearnable start (3.7e-3 m)
    assert raw.max_abs_error_rest_m < 1e-5
    assert faded.max_abs_error_start_m < 1e-5 and faded.max_abs_error_rest_m < 1e-5


def test_joint_metrics_per_joint_and_overall():
    from ilc_controller.metrics import joint_metrics, start_split
    r = np.array([[0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0]])
    y = np.array([[0.0, 1.0, 2.0, 2.5], [0.0, 0.1, -0.2, 0.0]])
    per = joint_metrics(r, y)
    assert [m.max_abs_error_m for m in per] == [0.5, 0.2]
    overall = trial_metrics(r, y)
    assert overall.max_abs_error_m == 0.5
    assert overall.sum_abs_error_m == pytest.approx(0.8)
    assert overall.rms_error_m == pytest.approx(np.sqrt((0.25 + 0.01 + 0.04) / 8))
    # one joint as a (1, N) array: the same figures as the 1-D pair
    assert trial_metrics(r[:1], y[:1]) == trial_metrics(r[0], y[0])
    split = start_split(r, y, dt=1.0, window_s=2.0)   # samples 0, 1 | 2, 3
    assert split.max_abs_error_start_m == pytest.approx(0.1)
    assert split.max_abs_error_rest_m == 0.5
