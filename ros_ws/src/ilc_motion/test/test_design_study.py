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
from ilc_testing.law_helpers import DC_MOTOR  # noqa: E402  (the textbook DC motor)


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
    assert set(by) == {'pd_type', 'norm_optimal', 'gradient', 'inverse', 'model_free',
                       'mimo_norm_optimal', 'constrained', 'mimo_gradient', 'mimo_inverse'}
    assert by['norm_optimal'].verdict == 'monotonic'
    # one joint: the MIMO law is the LTI norm-optimal law; the constrained law without
    # limits its QP form
    for name in ('mimo_norm_optimal', 'constrained'):
        assert by[name].verdict == 'monotonic', name
        np.testing.assert_allclose(by[name].max_abs_error_m, by['norm_optimal'].max_abs_error_m,
                                   rtol=1e-4, atol=1e-12)
    assert by['norm_optimal'].max_abs_error_m[-1] < 1e-6 * by['norm_optimal'].max_abs_error_m[0]
    # the slider-sized defaults: model-free beta = 2e4 diverges, the 100 Hz Q is refused
    assert by['model_free'].verdict == 'divergent'
    for name in ('inverse', 'mimo_inverse'):
        assert by[name].verdict == 'refused' and 'Nyquist' in by[name].messages[0], name
    # pd_type from u_fb on a plant without feedback learns nothing, and says so
    assert by['pd_type'].max_abs_error_m[-1] == pytest.approx(by['pd_type'].max_abs_error_m[0])
    assert by['pd_type'].verdict == 'learns nothing'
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
    from ilc_controller.design_study import _update, law_on_loop
    from ilc_controller.laws import LAW_SETTINGS
    dt, n = 1e-3, 2000
    r = _smooth_move(n, dt)
    g = control.c2d(control.tf([20.0], [0.05, 1.0, 0.0]), dt, 'zoh')
    c = control.c2d(control.tf([2.0, 40.0], [0.001, 1.0]), dt, 'zoh')
    tracking, to_y = control.feedback(g * c, 1), control.feedback(g, c)
    law_obj = law_on_loop(law, LAW_SETTINGS[law](), motor_loop, dt)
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


def _settings_that_run(name: str):
    """Settings the delay plant (Ts 0.01 s, no controller) can take: the defaults but a
    Q below Nyquist, learning from e, and a model-free step below its bound (0.19).
    """
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.laws import LAW_SETTINGS, ModelFreeSettings
    if name == 'pd_type':
        return ILCSettings(kp=0.2, kd_s=0.0, lead_samples=1, learning_signal='error')
    if name == 'inverse':
        return InverseSettings(gain=0.5, q_cutoff_hz=0.0)
    if name == 'model_free':
        return ModelFreeSettings(step_size=0.09)
    return LAW_SETTINGS[name]()


@pytest.mark.parametrize('name', ['pd_type', 'norm_optimal', 'gradient', 'inverse',
                                  'model_free', 'mimo_norm_optimal', 'constrained'])
def test_each_verdict_matches_the_offline_loop(tmp_path, name) -> None:
    """The study's prediction (lifted maps, FFT convolution) against offline_loop's
    time-domain simulation (lfilter of the interconnected loop) of the same file: the
    same verdict, and max|e| of every trial within 2 % (where above 1e-12 m).
    """
    from ilc_controller.offline_loop import build_law, load_loop as sim_loop, run_iterations
    from trajectory_server.profiles import printer_profile
    path = tmp_path / 'delay.yaml'
    path.write_text(DELAY_PLANT)
    ref = printer_profile(0.01, 6.0, 0.1, 0.5, 0.5, 0.0)
    settings = _settings_that_run(name)
    s = study_law(name, load_loop(path, 0.01), ref.position, settings, iterations=6, n_lift=120)
    run = run_iterations(build_law(name, settings, path, 0.01), sim_loop(path, ref), 6)
    got = run.max_errors()
    assert (s.verdict == 'divergent') == run.diverged, (s.verdict, run.reason)
    want = np.asarray(s.max_abs_error_m[:got.size])
    keep = want > 1e-12
    np.testing.assert_allclose(got[keep], want[keep], rtol=0.02)


def test_analyze_convergence_studies_the_users_model_file(tmp_path) -> None:
    """analyze_convergence --model-file analyses that model (it used to analyse the
    slider whatever the file), for pd_type and with --law all, --json, --plot.
    """
    import json
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[4]
    path = tmp_path / 'delay.yaml'
    path.write_text(DELAY_PLANT)
    cmd = [sys.executable, str(root / 'scripts' / 'analyze_convergence.py'), '--model-file',
           str(path), '--dt', '0.01', '--law-iterations', '3', '--n-lift', '80']
    one = subprocess.run(cmd + ['--law', 'pd_type'], capture_output=True, text=True, timeout=300)
    assert one.returncode == 2, one.stderr
    assert 'delay.yaml' in one.stdout and 'learns nothing' in one.stdout
    out = tmp_path / 'study.json'
    every = subprocess.run(cmd + ['--law', 'all', '--json', str(out), '--plot',
                                  str(tmp_path / 's.png'), '--learning-signal', 'error',
                                  '--kp', '0.2', '--kd-s', '0', '--inverse-q-cutoff-hz', '0',
                                  '--mimo-inverse-q-cutoff-hz', '0',
                                  '--model-free-step-size', '0.09'],
                           capture_output=True, text=True, timeout=300)
    assert every.returncode == 0, every.stdout + every.stderr
    data = json.loads(out.read_text())
    assert [law['law'] for law in data['study']['laws']] == [
        'pd_type', 'norm_optimal', 'gradient', 'inverse', 'model_free', 'mimo_norm_optimal',
        'constrained', 'mimo_gradient', 'mimo_inverse']
    assert all(law['verdict'] == 'monotonic' or law['verdict'] == 'asymptotic only'
               for law in data['study']['laws'])
    assert (tmp_path / 's.png').stat().st_size > 10_000


def test_the_study_predicts_the_noise_floor(motor_loop) -> None:
    """With a measurement noise sigma the study gives each law's predicted floor (the
    default norm-optimal's shrinkage keeps it near sigma); without, none.
    """
    r = _smooth_move(2000, 1e-3)
    noisy = study(motor_loop, r, ('norm_optimal', 'gradient', 'model_free'), iterations=2,
                  n_lift=60, noise_std_m=1e-6)
    by = {s.law: s for s in noisy.laws}
    assert 1e-6 <= by['norm_optimal'].noise_floor_rms_m <= 1.2e-6
    assert 1e-6 <= by['gradient'].noise_floor_rms_m <= 1.5e-6
    assert np.isnan(by['model_free'].noise_floor_rms_m)
    assert any('noise floor not predicted' in m for m in by['model_free'].messages)
    assert 'noise floor (norm_optimal)' in noisy.table()
    quiet = study(motor_loop, r, ('norm_optimal',), iterations=2, n_lift=60)
    assert np.isnan(quiet.laws[0].noise_floor_rms_m)


def test_a_measured_response_flags_the_law_it_breaks(tmp_path, motor_loop) -> None:
    """analyze_convergence --model-file M --true-model-file F.npz: each law's iteration
    factor on the measured response; a response 4x the model's breaks the gradient law
    at step 0.9 (1 − 0.9·2·4 < −1), not the same response measured as it is.
    """
    import subprocess
    import sys
    from ilc_model.frequency_response import FrequencyResponse
    root = Path(__file__).resolve().parents[4]
    model = tmp_path / 'motor.yaml'
    model.write_text(DC_MOTOR)
    f = np.linspace(0.0, 500.0, 201)
    p = motor_loop.to_output.frequency_response(f)
    cmd = [sys.executable, str(root / 'scripts' / 'analyze_convergence.py'), '--model-file',
           str(model), '--dt', '0.001', '--law', 'gradient', '--gradient-step-fraction', '0.9',
           '--law-iterations', '2', '--n-lift', '60']
    for scale, code in ((1.0, 0), (4.0, 2)):
        frf = FrequencyResponse(f, scale * p, np.ones_like(f), 1e-3, name=f'x{scale:g}')
        path = frf.save(tmp_path / f'frf{scale:g}.npz')
        out = subprocess.run(cmd + ['--true-model-file', str(path)], capture_output=True,
                             text=True, timeout=300)
        assert out.returncode == code, out.stdout + out.stderr
        assert 'gradient iteration factor max' in out.stdout
    assert 'measured iteration factor > 1' in out.stderr
