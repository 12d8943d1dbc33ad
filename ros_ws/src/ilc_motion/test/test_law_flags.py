"""The experiment CLI's law settings: a flag per learner ParamSpec (``--law`` with every
law), ``--set`` numbers, and the settings check before any node starts
(ilc_motion.settings_gate; one ``error:`` line, exit code 2).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')  # node_defaults imports the node modules (no ROS graph needed)

from ilc_controller.laws import LAWS  # noqa: E402
from ilc_controller.learner_params import PARAMETERS  # noqa: E402
from ilc_motion.experiment import PAPER_EXPERIMENT, ExperimentConfig  # noqa: E402
from ilc_motion.law_flags import FLAG_PARAMETERS, NOT_FLAGS, flag_of, parse_value  # noqa: E402
from ilc_motion.settings_gate import settings_refusals  # noqa: E402

ROOT = Path(__file__).resolve().parents[4]
#: The user's model: a second-order plant with a one-sample delay at Ts = 0.01 s, no
#: controller (test_settings_check.delayed_second_order as a transfer function).
USER_MODEL = ('plant:\n  num: [0.2, 0.05]\n  den: [1.0, -1.6, 0.68, 0.0]\n  dt: 0.01\n')
NYQUIST_LINE = ('error: ilc_learner.inverse_q_cutoff_hz = 100 Hz must be below the Nyquist '
                'frequency 50 Hz at dt = 0.01 s (try ')


@pytest.fixture
def run_experiment(load_script):
    return load_script('run_experiment')


def _config(run_experiment, argv: list[str]) -> ExperimentConfig:
    return run_experiment.experiment_config(run_experiment.build_parser().parse_args(argv))


def _user_experiment(tmp_path: Path, law: str) -> Path:
    model = tmp_path / 'user.yaml'
    model.write_text(USER_MODEL)
    path = tmp_path / f'{law}.yaml'
    path.write_text(f'name: user\niterations: 2\nshared:\n  dt_s: 0.01\nnodes:\n  ilc_learner:\n'
                    f'    law: {law}\n    model_file: {model}\n  trajectory_server:\n'
                    '    duration_s: 1.0\n')
    return path


def test_every_learner_parameter_has_a_flag(run_experiment) -> None:
    parser = run_experiment.build_parser()
    options = parser._option_string_actions
    assert {s.name for s in FLAG_PARAMETERS} | NOT_FLAGS == {s.name for s in PARAMETERS}
    for spec in FLAG_PARAMETERS:
        action = options[flag_of(spec.name)]
        assert spec.description.replace('%', '%%') in action.help, spec.name
        assert repr(spec.default) in action.help
        if spec.min_value is not None:
            assert f'{spec.min_value:g} .. {spec.max_value:g}' in action.help
    assert tuple(options['--law'].choices) == LAWS and 'model_free' in LAWS


def test_a_flag_is_the_same_as_set(run_experiment) -> None:
    by_flag = _config(run_experiment, ['--law', 'model_free', '--model-free-step-size', '2E3',
                                       '--norm-optimal-error-weight', '1e10', '--lead-samples',
                                       '2', '--enabled', 'true'])
    by_set = _config(run_experiment, [
        '--set', 'ilc_learner.law=model_free', '--set', 'ilc_learner.model_free_step_size=2E3',
        '--set', 'ilc_learner.norm_optimal_error_weight=1e10',
        '--set', 'ilc_learner.lead_samples=2', '--set', 'ilc_learner.enabled=true'])
    assert by_flag.nodes == by_set.nodes
    assert by_flag.nodes['ilc_learner'] == {'law': 'model_free', 'model_free_step_size': 2000.0,
                                            'norm_optimal_error_weight': 1e10,
                                            'lead_samples': 2, 'enabled': True}
    # --set is applied after the flags
    assert _config(run_experiment, ['--kp', '2', '--set', 'ilc_learner.kp=3.0']
                   ).nodes['ilc_learner']['kp'] == 3.0


def test_a_flag_out_of_its_range_is_refused_by_the_spec(run_experiment) -> None:
    from ilc_motion.errors import ExperimentError
    with pytest.raises(ExperimentError, match=r'flags: invalid parameters:\n  - '
                       r'nodes.ilc_learner.inverse_gain = 3.0 is out of range'):
        _config(run_experiment, ['--inverse-gain', '3.0'])
    with pytest.raises(SystemExit):
        run_experiment.build_parser().parse_args(['--law', 'magic'])


def test_set_reads_every_number_and_refuses_nan_and_inf(run_experiment) -> None:
    assert [parse_value(t) for t in ('1e-6', '2E3', '.5', '-1e+2', '1', '1.0', 'true', 'x')] \
        == [1e-6, 2000.0, 0.5, -100.0, 1, 1.0, True, 'x']
    assert type(parse_value('1')) is int and type(parse_value('1e-6')) is float
    config = _config(run_experiment, ['--set', 'slider_sim.noise_std_m=1e-6'])
    assert config.nodes['slider_sim']['noise_std_m'] == 1e-6
    for text in ('nan', 'NaN', '.nan', 'inf', '-inf', '.inf', 'Infinity'):
        with pytest.raises(argparse.ArgumentTypeError,
                           match=rf"--set ilc_learner.kp = '{text}' is not a finite number"):
            _config(run_experiment, ['--set', f'ilc_learner.kp={text}'])
    with pytest.raises(SystemExit):
        run_experiment.build_parser().parse_args(['--kp', 'nan'])


def test_the_flags_read_the_specs_without_rclpy() -> None:
    code = ('import argparse, sys\nfrom ilc_motion.law_flags import add_law_flags\n'
            'p = argparse.ArgumentParser(); n = add_law_flags(p)\n'
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\nprint(len(n))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) == len(FLAG_PARAMETERS)


@pytest.mark.parametrize('law', LAWS)
def test_the_default_experiment_passes_every_check(law: str) -> None:
    config = ExperimentConfig.from_yaml(PAPER_EXPERIMENT)
    config.nodes.setdefault('ilc_learner', {})['law'] = law
    assert settings_refusals(config) == []


def test_the_users_model_is_refused_for_each_default(tmp_path: Path) -> None:
    refused = {law: settings_refusals(ExperimentConfig.from_yaml(_user_experiment(tmp_path, law)))
               for law in LAWS}
    assert refused['inverse'][0].startswith(NYQUIST_LINE.removeprefix('error: '))
    assert [line.split(' = ')[0] for line in refused['model_free']] == [
        'ilc_learner.model_free_step_size']
    assert refused['pd_type'] == [
        "ilc_learner.learning_signal = feedback must be 'error' when the loop has no feedback "
        'controller (model file user.yaml has none: u_fb = 0, nothing would be learned) '
        '(try error)']
    assert refused['norm_optimal'] == refused['gradient'] == []


def test_model_free_in_the_config_gets_the_design_study(tmp_path: Path) -> None:
    """law: model_free in --config: no refusal; the design check is skipped when the
    learner is disabled (it failed there before), and else studies the model-free law on
    the run's slider loop.
    """
    from ilc_motion.design_check import check_design
    from rich.console import Console
    path = tmp_path / 'mf.yaml'
    path.write_text('nodes:\n  ilc_learner:\n    law: model_free\n    enabled: false\n')
    config = ExperimentConfig.from_yaml(path)
    assert settings_refusals(config) == []
    console = Console(quiet=True)
    assert check_design(config, tmp_path, console, learning=False) is None
    assert not (tmp_path / 'convergence.txt').exists()
    (tmp_path / 'params.yaml').write_text('nodes:\n  ilc_learner:\n    law: model_free\n')
    check_design(config, tmp_path, console)
    text = (tmp_path / 'convergence.txt').read_text()
    assert 'design OK (model_free: non-expansive (slow))' in text


def test_a_bad_setting_is_refused_before_any_node_starts(run_experiment, tmp_path, capsys,
                                                         monkeypatch) -> None:
    """main(): exit 2 and one line, with no node process started nor run folder made."""
    from ilc_motion import orchestrator
    started: list[str] = []

    def launched(what: str):
        def record(*_args: object) -> None:
            started.append(what)
            raise RuntimeError(f'{what} before the settings check')
        return record
    monkeypatch.setattr(orchestrator.NodeProcess, 'start', launched('a node process'))
    monkeypatch.setattr(orchestrator.Orchestrator, '_open_run_folder', launched('run folder'))
    run_dir = tmp_path / 'run'
    code = run_experiment.main(['--config', str(_user_experiment(tmp_path, 'inverse')),
                                '--run-dir', str(run_dir)])
    out = capsys.readouterr().out.splitlines()
    assert code == 2 and len(out) == 1 and out[0].startswith(NYQUIST_LINE), out
    assert started == [] and not run_dir.exists()


def test_the_cli_exits_2_with_one_line(tmp_path: Path) -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    run_dir = tmp_path / 'run'
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--config',
         str(_user_experiment(tmp_path, 'pd_type')), '--run-dir', str(run_dir),
         '--inverse-q-cutoff-hz', '100', '--law', 'inverse'],
        env=env, capture_output=True, text=True, timeout=120)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout.splitlines() == [proc.stdout.strip()] and proc.stderr == ''
    assert proc.stdout.startswith(NYQUIST_LINE)
    assert not run_dir.exists(), 'the run folder (made before any node starts) exists'
    print(f'refused in {elapsed:.2f} s')


def test_several_joints_name_the_joint_and_check_the_model_file(run_experiment,
                                                              tmp_path) -> None:
    gantry = str(ROOT / 'scripts' / 'config' / 'gantry_xy.yaml')
    for law in LAWS:   # every law: the run gives the model-based ones a coupled model file
        config = _config(run_experiment, ['--config', gantry, '--law', law])
        assert settings_refusals(config) == [], law
    one_joint = tmp_path / 'slider.yaml'
    one_joint.write_text('rigid_slider: {}\npd: {kp_a_per_m: 207.8, kd_as_per_m: 4.1}\n')
    config = _config(run_experiment, ['--config', gantry, '--law', 'mimo_norm_optimal',
                                      '--set', f'ilc_learner.model_file={one_joint}'])
    [line] = settings_refusals(config)
    assert line.startswith(f'ilc_learner.model_file: {one_joint} is not a coupled model '
                           'file'), line
    config = _config(run_experiment, ['--config', gantry, '--set',
                                      'ilc_learner.gantry_y.q_cutoff_hz=500'])
    [line] = settings_refusals(config)
    assert line.startswith('ilc_learner.gantry_y.q_cutoff_hz = 500 Hz must be below the '
                           'Nyquist frequency 500 Hz at dt = 0.001 s (try ')
