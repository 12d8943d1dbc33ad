"""The default experiment's figures, in pure numpy (simulate_closed_loop iterated).

Rigid plant (paper eq. 4, tanh(1000 v) Coulomb), 1 kHz, 10 s printer profile
(quintic 0 -> 0.1 m in 0.2 s, 0.5 s dwells), 2 N step disturbance from t = 8 s,
PD Kp = 207.8 A/m, Kd = 4.10 A s/m (10 Hz, ζ = 0.7), ILC learning from the PD output
(paper eq. 16) with kp = 1, kd = 0.0128 s = m/(km Kd), one-sample lead, no Q-filter.
A whole 10 s trial takes a fraction of a second in numpy, so the full
30-iteration checks run by default.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_controller.ilc import ILCSettings
from ilc_controller.laws.pd_type import PDTypeLaw
from ilc_controller.metrics import trial_metrics
from ilc_controller.pd import PDController
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant
from ilc_model.simulation import SliderSimulation
from trajectory_server.profiles import printer_profile

DT = 1e-3


def _iterate(plant: LinearFrictionPlant, iterations: int, settings: ILCSettings):
    ref = printer_profile(dt=DT)
    sim = SliderSimulation(plant, DT, disturbance=Disturbance(2.0, 8.0))
    pd = PDController(207.8, 4.10)
    ilc = PDTypeLaw(settings, DT)
    du = np.zeros(ref.n)
    peaks, sums = [], []
    for k in range(iterations + 1):
        trial = simulate_closed_loop(sim, ref, pd, du, trial=k)
        m = trial_metrics(trial['r'], trial['y'])
        peaks.append(m.max_abs_error_m)
        sums.append(m.sum_abs_error_m)
        if not np.isfinite(m.max_abs_error_m) or m.max_abs_error_m > 1.0:
            break
        du = ilc.update(du, trial)
    return np.array(peaks), np.array(sums)


def _assert_no_growth(peaks: np.ndarray, first: int) -> None:
    """From iteration ``first`` on, no trial is worse than 1.25x the best so far."""
    for k in range(first, len(peaks)):
        assert peaks[k] <= 1.25 * peaks[:k].min(), (k, peaks[k], peaks[:k].min())


def test_pd_only_peak_error_matches_the_paper():
    peaks, _ = _iterate(LinearFrictionPlant.rigid(), 0, ILCSettings())
    assert 6.5e-3 < peaks[0] < 7.0e-3  # paper: "less than 7e-3 m"; here 6.99e-3 m


@pytest.mark.slow
def test_ilc_default_rigid_30_iterations():
    peaks, sums = _iterate(LinearFrictionPlant.rigid(), 30, ILCSettings())
    assert len(peaks) == 31
    assert peaks[0] == pytest.approx(6.99e-3, rel=0.01)
    assert peaks[:6].min() < 2e-4          # 1.7e-4 m at iteration 3
    assert peaks[10] < 2e-5                # 9.5e-6 m
    assert peaks[30] < 2e-6                # 1.25e-6 m, still improving
    assert peaks[30] < peaks[20] < peaks[10] < peaks[5]
    assert np.all(np.diff(peaks[14:]) < 0.0)
    _assert_no_growth(peaks, 1)
    assert sums[30] < 1e-3 * sums[0]       # paper's ε = Σ|e|: 11.4 m -> 3.4e-3 m
    assert np.all(np.diff(sums[13:]) < 0.0)


@pytest.mark.slow
def test_ilc_default_on_the_flexible_plant_30_iterations():
    """Same controller and learning law on the belt + frame model as the true plant."""
    peaks, sums = _iterate(LinearFrictionPlant.flexible(), 30, ILCSettings())
    assert len(peaks) == 31
    assert 6.5e-3 < peaks[0] < 8.0e-3       # 7.39e-3 m
    assert peaks[:6].min() < 2e-4           # 1.8e-4 m at iteration 3
    assert peaks[30] < 5e-6                 # 2.4e-6 m
    assert peaks[30] < peaks[20] < peaks[10] < peaks[5]
    _assert_no_growth(peaks, 1)
    assert sums[30] < sums[20] < sums[10]


@pytest.mark.slow
def test_without_lead_the_learning_diverges():
    """λ = 0 fails the sampled learning circle at the Nyquist frequency
    (max |1 - Gc L| = 2.08): converges for a few trials, then blows up.
    """
    peaks, _ = _iterate(LinearFrictionPlant.rigid(), 30, ILCSettings(lead_samples=0))
    assert peaks[:10].min() < 3e-5
    assert peaks[-1] > 100 * peaks[:10].min()
