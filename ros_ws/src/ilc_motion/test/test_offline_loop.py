"""Offline iterations of every law on model files the project did not write
(ilc_controller.offline_loop, scripts/simulate_laws.py).

Models (written in tmp_path): a textbook DC motor position plant K/(s(Ts + 1)),
K = 2 m/(A·s), T = 0.1 s, with a PD controller Kp + Kd·s/(τs + 1), Kp = 50 A/m,
Kd = 1 A·s/m, τ = 1 ms, both continuous (ZOH at dt = 1 ms); and a discrete
second-order plant 0.05/((z − 0.9)(z − 0.8)) [m/A] (one sample of delay beyond the
ZOH's) with no controller. References: the printer profile over 1.5-2 s.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_controller.laws import LAW_SETTINGS, LAWS, MODEL_LAWS
from ilc_controller.laws import model_from_file
from ilc_controller.offline_loop import (LinearLoop, SliderLoop, build_law, predicted_errors,
                                         load_loop, model_file_dt, run_iterations)
from trajectory_server.profiles import printer_profile

DT = 1e-3
ROOT = Path(__file__).resolve().parents[4]
MOTOR = {'plant': {'num': [2.0], 'den': [0.1, 1.0, 0.0]},
         'controller': {'num': [50.0 * 1e-3 + 1.0, 50.0], 'den': [1e-3, 1.0]}}
DELAY = {'plant': {'num': [0.05], 'den': [1.0, -1.7, 0.72], 'dt': DT}}


def _write(tmp_path: Path, name: str, doc: dict) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture
def motor(tmp_path: Path) -> Path:
    return _write(tmp_path, 'motor.yaml', MOTOR)


@pytest.fixture
def delay(tmp_path: Path) -> Path:
    return _write(tmp_path, 'delay.yaml', DELAY)


def _run(path: Path, name: str, iterations: int, duration_s: float = 1.5, **changes):
    ref = printer_profile(DT, duration_s)
    loop = load_loop(path, ref)
    settings = LAW_SETTINGS[name](**changes)
    return run_iterations(build_law(name, settings, path, DT), loop, iterations)


@pytest.mark.parametrize('name', LAWS)
def test_every_law_runs_on_the_dc_motor(motor: Path, name: str):
    # model_free's default β = 2e4 is tuned for the slider (‖P‖ ≈ 1/207.8 m/A): on this
    # loop (‖P‖ ≈ 1/50 m/A, β < 2/‖P‖² ≈ 5e3) it diverges, as the command shows
    run = _run(motor, name, 3, **({'step_size': 1e3} if name == 'model_free' else {}))
    errors = run.max_errors()
    assert not run.diverged, run.reason
    assert errors.size == 4 and np.all(np.isfinite(errors))
    assert errors[-1] < 0.7 * errors[0], errors
    assert run.excitation_trials == (3 if name == 'model_free' else 0)
    kinds = [t.kind for t in run.trials]
    assert kinds[0] == 'pd' and kinds.count('ilc') == 3


@pytest.mark.parametrize('name', LAWS)
def test_every_law_runs_without_a_controller(delay: Path, name: str):
    run = _run(delay, name, 2, **({'step_size': 0.1} if name == 'model_free' else {}))  # ‖P‖ = 2.5
    assert not run.diverged, run.reason
    errors = run.max_errors()
    if name == 'pd_type':   # learns from u_fb, which is 0 without a controller
        assert np.all(errors == errors[0])
    else:
        assert errors[-1] < errors[0], errors


def test_norm_optimal_converges_monotonically(motor: Path):
    run = _run(motor, 'norm_optimal', 5)
    errors, rms = run.max_errors(), run.rms_errors()
    assert np.all(np.diff(errors) < 0.0), errors
    assert np.all(np.diff(rms) < 0.0), rms
    assert errors[-1] < 1e-4 * errors[0]


def test_loop_without_a_controller(delay: Path):
    loop = load_loop(delay, printer_profile(DT, 1.0))
    assert isinstance(loop, LinearLoop) and model_file_dt(delay) == DT
    assert not loop.exact_state_space   # lfilter of the transfer functions
    du = np.zeros(loop.n)
    du[0] = 1.0
    data = loop.run(du)
    assert np.all(data['u_fb'] == 0.0)
    np.testing.assert_array_equal(data['u'], du)
    np.testing.assert_array_equal(data['u_ff'], du)
    # y = G Δu: 0.05/((z − 0.9)(z − 0.8)), first non-zero sample two samples late
    assert data['y'][:2].tolist() == [0.0, 0.0]
    assert data['y'][2] == pytest.approx(0.05)
    assert data['y'][3] == pytest.approx(0.05 * 1.7)
    np.testing.assert_allclose(data['e'], data['r'] - data['y'])


def test_loop_with_a_controller_matches_the_design_model(motor: Path):
    """e_0 = r − CG/(1 + CG) r, and e_k − e_0 = −P Δu with P the model file's closed
    loop (laws.model_from_file).
    """
    import control
    from ilc_model.lti_section import control_system
    ref = printer_profile(DT, 1.5)
    loop = load_loop(motor, ref)
    g, c = (control_system(k, MOTOR[k], DT) for k in ('plant', 'controller'))
    tracking = control.forced_response(control.feedback(c * g, 1), U=ref.position).outputs
    np.testing.assert_allclose(loop.run(np.zeros(ref.n))['e'], ref.position - tracking,
                               atol=1e-12, rtol=0)
    rng = np.random.default_rng(3)
    du = rng.standard_normal(ref.n) * 0.01
    d0, d1 = loop.run(np.zeros(ref.n)), loop.run(du)
    p = model_from_file('gradient', motor, DT)
    np.testing.assert_allclose(d1['e'] - d0['e'], -p.forward(du), atol=1e-12, rtol=0)
    np.testing.assert_allclose(d1['u'], d1['u_fb'] + du)
    assert np.max(np.abs(d1['u_fb'])) > 0.0


def test_a_high_order_loop_steps_its_state_space():
    """Eight repeated poles at 0.99: the transfer function's impulse response is not
    exact to 1e-9, so the loop steps the state space (the DC motor's is exact).
    """
    import control
    from ilc_model.design_model import DesignModel
    n = 8
    a, b, c = np.eye(n) * 0.99 + np.eye(n, k=-1) * 0.01, np.eye(n, 1), np.eye(1, n, n - 1)
    ref = printer_profile(DT, 1.0)
    loop = LinearLoop(control.ss(a, b, c, 0.0, DT), None, ref)
    assert loop.exact_state_space
    du = np.random.default_rng(1).standard_normal(ref.n)
    want = DesignModel(a, b[:, 0], c[0], 0.0, DT).forward(du)
    np.testing.assert_allclose(loop.run(du)['y'], want, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize('name', MODEL_LAWS)
def test_prediction_matches_the_loop(motor: Path, name: str):
    """The design study's prediction (the law on the loop's trial maps) agrees with the
    time-domain loop.
    """
    ref = printer_profile(DT, 1.5)
    loop = load_loop(motor, ref)
    settings = LAW_SETTINGS[name]()
    run = run_iterations(build_law(name, settings, motor, DT), loop, 4)
    predicted = predicted_errors(name, settings, motor, loop, 4)
    np.testing.assert_allclose(run.max_errors(), predicted, rtol=0.02)
    assert predicted[-1] < 0.5 * predicted[0]


def test_measurement_noise_is_seeded(motor: Path):
    ref = printer_profile(DT, 1.0)
    a, b = (load_loop(motor, ref, 1e-5, seed).run(np.zeros(ref.n), 1) for seed in (7, 7))
    c = load_loop(motor, ref, 1e-5, 8).run(np.zeros(ref.n), 1)
    np.testing.assert_array_equal(a['y'], b['y'])
    assert np.std(a['y'] - c['y']) == pytest.approx(math.sqrt(2) * 1e-5, rel=0.2)


def test_the_slider_runs_its_nonlinear_loop(tmp_path: Path):
    from ilc_controller.pd import PDController
    from ilc_model.disturbance import Disturbance
    from ilc_model.slider import LinearFrictionPlant
    from ilc_model.simulation import SliderSimulation
    path = _write(tmp_path, 'slider.yaml', {'rigid_slider': {},
                                             'pd': {'kp_a_per_m': 207.8, 'kd_as_per_m': 4.1}})
    ref = printer_profile(DT, 8.5)   # past the step disturbance's start, 8 s
    loop = load_loop(path, ref)
    assert isinstance(loop, SliderLoop) and model_file_dt(path) is None
    direct = simulate_closed_loop(SliderSimulation(LinearFrictionPlant.rigid(), DT,
                                                   disturbance=Disturbance(),
                                                   current_limit_a=10.0),
                                  ref, PDController(207.8, 4.1), np.zeros(ref.n))
    np.testing.assert_array_equal(loop.run(np.zeros(ref.n), 0)['e'], direct['e'])
    run = run_iterations(build_law('norm_optimal', LAW_SETTINGS['norm_optimal'](), path, DT,
                                   loop.current_limit_a), loop, 2)
    assert not run.diverged and run.max_errors()[-1] < 0.1 * run.max_errors()[0]


# ------------------------------------------------------------------------- the command
def _cli():
    from ilc_motion.simulate_laws import main
    return main


def _main(argv: list[str]) -> int:
    try:
        return _cli()(argv)
    except SystemExit as exc:   # argparse's usage errors
        return int(exc.code or 0)


def test_cli_runs_and_writes_json_and_plot(motor: Path, tmp_path: Path, capsys):
    out, png = tmp_path / 'out.json', tmp_path / 'out.png'
    code = _main(['--model-file', str(motor), '--dt', '0.001', '--duration-s', '1.5',
                  '--laws', 'norm_optimal,model_free', '--iterations', '2',
                  '--model-free-step-size', '1e3', '--model-free-excitation-a', '1e-6',
                  '--json', str(out), '--plot', str(png), '--predict'])
    text = capsys.readouterr().out
    assert code == 0, text
    assert 'exc' in text and 'norm_optimal' in text and 'predicted [m]' in text
    doc = json.loads(out.read_text())
    assert doc['samples'] == 1500 and doc['dt_s'] == 0.001
    no = doc['laws']['norm_optimal']
    loop = [t['max_abs_error_m'] for t in no['trials']]
    np.testing.assert_allclose(no['predicted_max_abs_error_m'], loop, rtol=0.02)
    mf = doc['laws']['model_free']
    assert len(mf['predicted_max_abs_error_m']) == 3   # trial 0 and 2 iterations
    assert mf['settings'] == {'step_size': 1e3, 'excitation_a': 1e-6}
    assert mf['excitation_trials'] == 2 and len(mf['trials']) == 5
    assert png.stat().st_size > 1000


@pytest.mark.parametrize('extra', [
    ['--model-free-step-size', '1e12', '--laws', 'model_free'],
    ['--inverse-gain', '1.9', '--inverse-q-cutoff-hz', '0', '--laws', 'inverse',
     '--design-model-file', 'WRONG'],
])
def test_cli_exit_2_for_a_diverging_law(motor: Path, tmp_path: Path, capsys, extra):
    wrong = dict(MOTOR, plant={'num': [0.5], 'den': [0.1, 1.0, 0.0]})  # K 4x too small
    extra = [str(_write(tmp_path, 'wrong.yaml', wrong)) if a == 'WRONG' else a for a in extra]
    code = _main(['--model-file', str(motor), '--dt', '0.001', '--duration-s', '1.5',
                  '--iterations', '4', '--json', str(tmp_path / 'out.json')] + extra)
    captured = capsys.readouterr()
    assert code == 2, captured.out + captured.err
    assert 'DIVERGED' in captured.out and 'diverged' in captured.err
    doc = json.loads((tmp_path / 'out.json').read_text())   # strict JSON (no NaN)
    assert next(iter(doc['laws'].values()))['diverged'] is True


@pytest.mark.parametrize('argv, message', [
    (['--model-file', 'MISSING'], 'no such file'),
    (['--inverse-gain', 'nan'], 'not a finite number'),
    (['--inverse-gain'], 'expected one argument'),
    (['--inverse-nope', '1'], 'unrecognized arguments'),
    (['--inverse-gain', '5'], 'gain'),
    (['--laws', 'nope'], 'unknown'),
    (['--iterations', 'x'], 'invalid int'),
    (['--dt', ''], 'invalid float'),
])
def test_cli_exit_1_for_bad_input(motor: Path, tmp_path: Path, capsys, argv, message):
    argv = [str(tmp_path / 'missing.yaml') if a == 'MISSING' else a for a in argv]
    if '--model-file' not in argv:
        argv = ['--model-file', str(motor), '--dt', '0.001'] + argv
    code = _main(argv)
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_cli_takes_a_reference_csv(delay: Path, tmp_path: Path, capsys):
    t = np.arange(1200) * DT
    csv = tmp_path / 'ref.csv'
    rows = ''.join(f'{a!r},{0.01 * (1 - math.cos(a))!r}\n' for a in t.tolist())
    csv.write_text('t,position\n' + rows)
    out = tmp_path / 'out.json'
    assert _main(['--model-file', str(delay), '--reference-csv', str(csv), '--laws',
                  'gradient', '--iterations', '1', '--json', str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc['samples'] == 1200
    assert doc['laws']['gradient']['trials'][0]['max_abs_error_m'] == pytest.approx(
        0.01 * (1 - math.cos(1.199)), rel=1e-9)   # the plant starts at rest: e_0 = r


def test_cli_needs_dt_for_a_continuous_model(motor: Path, delay: Path, capsys):
    assert _main(['--model-file', str(motor)]) == 1
    assert 'give --dt' in capsys.readouterr().err
    assert _main(['--model-file', str(delay), '--duration-s', '1', '--laws', 'inverse',
                  '--iterations', '1']) == 0
