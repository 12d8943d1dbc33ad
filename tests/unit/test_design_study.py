"""The design study on plants the project did not write (ilc_controller.design_study):
verdicts of every law, predicted trials against a time-domain simulation.
"""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('control')

import control  # noqa: E402

from ilc_controller.design_study import study, study_law  # noqa: E402
from ilc_controller.laws import InverseSettings  # noqa: E402
from ilc_model.model_file import load_loop  # noqa: E402

# A second-order discrete plant with a one-sample delay (a zero at z = 0 in num), no
# feedback controller: the user plant. Poles 0.8, 0.8; DC gain 0.1/0.04 = 2.5.
DELAY_PLANT = """plant:
  num: [0.0, 0.1, 0.0]
  den: [1.0, -1.6, 0.64]
  dt: 0.01
"""
# Textbook DC-motor position plant K/(s(τs+1)), K = 20 m/(A·s), τ = 0.05 s, with a
# filtered PD controller (2 + 40 s)/(1 + 0.001 s) [A/m], both continuous (ZOH at dt).
DC_MOTOR = """plant:
  num: [20.0]
  den: [0.05, 1.0, 0.0]
controller:
  num: [2.0, 40.0]
  den: [0.001, 1.0]
"""


def _smooth_move(n: int, dt: float) -> np.ndarray:
    t = np.arange(n) * dt
    s = np.clip(t / (0.7 * t[-1]), 0.0, 1.0)
    return 0.1 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


@pytest.fixture(scope='module')
def delay_loop(tmp_path_factory):
    path = Path(tmp_path_factory.mktemp('m')) / 'delay.yaml'
    path.write_text(DELAY_PLANT)
    return load_loop(path, 0.01)


@pytest.fixture(scope='module')
def motor_loop(tmp_path_factory):
    path = Path(tmp_path_factory.mktemp('m')) / 'motor.yaml'
    path.write_text(DC_MOTOR)
    return load_loop(path, 1e-3)


def test_every_law_gets_a_verdict_on_the_users_plant(delay_loop) -> None:
    r = _smooth_move(300, 0.01)
    res = study(delay_loop, r, iterations=6, n_lift=100)
    by = {s.law: s for s in res.laws}
    assert set(by) == {'pd_type', 'norm_optimal', 'gradient', 'inverse', 'model_free'}
    assert by['norm_optimal'].verdict == 'monotonic'
    assert by['norm_optimal'].max_abs_error_m[-1] < 1e-6 * by['norm_optimal'].max_abs_error_m[0]
    # the slider-sized defaults: model-free beta = 2e4 diverges, the 100 Hz Q is refused
    assert by['model_free'].verdict == 'divergent'
    assert by['inverse'].verdict == 'refused' and 'Nyquist' in by['inverse'].messages[0]
    # pd_type from u_fb on a plant without feedback learns nothing, and says so
    assert by['pd_type'].max_abs_error_m[-1] == pytest.approx(by['pd_type'].max_abs_error_m[0])
    assert any('no feedback controller' in m for m in by['pd_type'].messages)
    assert res.flagged
    d = res.to_dict()
    assert d['laws'][1]['verdict'] == 'monotonic' and d['flagged'] is True


def test_the_inverse_law_converges_on_the_delay_plant(delay_loop) -> None:
    """With a Q below Nyquist (none), the inverse of the one-sample-delay plant is
    exact: the lifted verdict converges and so do the predicted trials.
    """
    r = _smooth_move(300, 0.01)
    s = study_law('inverse', delay_loop, r, InverseSettings(gain=0.5, q_cutoff_hz=0.0))
    assert s.verdict != 'divergent' and s.verdict != 'refused'
    assert s.max_abs_error_m[-1] < s.max_abs_error_m[0]


@pytest.mark.parametrize('law', ['norm_optimal', 'gradient', 'pd_type'])
def test_the_predicted_trials_match_a_time_domain_simulation(motor_loop, law) -> None:
    """Each predicted trial against python-control's forced_response of the same plant
    and controller with the law's Δu: e_k agree to 1e-6 of e_0 (different arithmetic:
    state-space recursion vs. FFT convolution of truncated impulse responses).
    """
    from ilc_controller.design_study import _build, _update
    from ilc_controller.laws import LAW_SETTINGS
    dt, n = 1e-3, 2000
    r = _smooth_move(n, dt)
    g = control.c2d(control.tf([20.0], [0.05, 1.0, 0.0]), dt, 'zoh')
    c = control.c2d(control.tf([2.0, 40.0], [0.001, 1.0]), dt, 'zoh')
    tracking, to_y = control.feedback(g * c, 1), control.feedback(g, c)
    law_obj = _build(law, LAW_SETTINGS[law](), motor_loop, dt)
    free = motor_loop.free(r)
    du = np.zeros(n)
    t = np.arange(n) * dt
    for _ in range(4):
        trial = motor_loop.trial(r, du, free)
        y_sim = (control.forced_response(tracking, t, r).outputs
                 + control.forced_response(to_y, t, du).outputs)
        np.testing.assert_allclose(trial['y'], y_sim, rtol=0,
                                   atol=1e-6 * float(np.max(np.abs(r - free[0]))))
        du, _ = _update(law_obj, du, trial, motor_loop, r, free)
