"""End-to-end: a short orchestrated experiment, checked with an independent bag reader.

The experiment runs through the CLI (scripts/run_experiment.py) in its own process;
the bags are read with ``mcap`` + ``mcap_ros2`` (not ros_ws/src/ilc_motion/ilc_motion/bags.py),
so the recorder, the orchestrator's figures and the bag format are checked
independently of the project's reader.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[5]
ITERATIONS = 3
DURATION_S = 2.0
DT_S = 1e-3
N = int(round(DURATION_S / DT_S))


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run a 2 s, 3-iteration experiment once for every test of this module (trial 1
    LFFC + PD, as the paper's plan).
    """
    base = tmp_path_factory.mktemp('experiment')
    config = {
        'name': 'it', 'iterations': ITERATIONS, 'tolerance_m': 0.0, 'lffc_trials': 1,
        'trial_timeout_s': 30.0, 'ready_timeout_s': 30.0,
        'shared': {'dt_s': DT_S},
        'nodes': {
            'trajectory_server': {'profile': 'printer', 'duration_s': DURATION_S},
            'slider_sim': {'disturbance_force_n': 2.0, 'disturbance_start_s': 1.5},
        },
    }
    config_path = base / 'experiment.yaml'
    config_path.write_text(yaml.safe_dump(config))
    run = base / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', COLUMNS='1000')
    env.pop('ROS_STATIC_PEERS', None)
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--config',
         str(config_path), '--run-dir', str(run)],
        env=env, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, f'experiment failed:\n{proc.stdout}\n{proc.stderr}'
    (base / 'stdout.txt').write_text(proc.stdout)
    return run


def test_phase_timings_come_just_before_the_report_path(run_dir: Path) -> None:
    """The run ends with the time per phase, then the report's path; summary.json keeps
    the times (no set-up: the run was not started by make).
    """
    lines = (run_dir.parent / 'stdout.txt').read_text().rstrip().splitlines()
    assert lines[-1] == f'report: {run_dir / "report" / "report.md"}', lines[-3:]
    assert lines[-2].startswith('time per phase: set-up not run by make, start '), lines[-3:]
    timings = json.loads((run_dir / 'summary.json').read_text())['phase_timings_s']
    assert timings['setup'] is None
    assert {'start', 'trials', 'report'} <= set(timings)
    assert all(timings[key] > 0.0 for key in ('start', 'trials', 'report')), timings


def _decoded(mcap_path: Path, topic: str) -> list:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(mcap_path, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        return [decoded for _s, _c, _m, decoded in reader.iter_decoded_messages(topics=[topic])]


def _mcap_file(bag: Path) -> Path:
    files = sorted(bag.glob('*.mcap'))
    assert len(files) == 1, f'{bag}: expected one .mcap, got {files}'
    return files[0]


def _error_from_mcap(mcap_path: Path) -> np.ndarray:
    """E = r − y over the N samples, from the standard messages alone."""
    refs = _decoded(mcap_path, '/reference')
    assert refs, 'no reference in the bag'
    points = refs[-1].points
    r = np.array([p.positions[0] for p in points])
    tfs = np.array([p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in points])
    dt_ns = int(tfs[1] - tfs[0])
    y = np.full(r.size, np.nan)
    for state in _decoded(mcap_path, '/slider/state'):
        stamp = state.header.stamp.sec * 10**9 + state.header.stamp.nanosec
        n, rem = divmod(stamp, dt_ns)
        assert rem == 0, f'state stamp {stamp} ns is not a multiple of dt'
        if n < r.size:
            y[n] = state.position[0]
    assert not np.isnan(y).any(), 'a sample has no state'
    return r - y


def test_run_folder_and_params(run_dir: Path) -> None:
    for name in ('params.yaml', 'summary.csv', 'summary.json', 'logs', 'learner', 'bags'):
        assert (run_dir / name).exists(), name
    params = yaml.safe_load((run_dir / 'params.yaml').read_text())
    assert set(params['nodes']) == {'trajectory_server', 'slider_sim', 'pd_controller',
                                    'ilc_learner'}
    assert params['nodes']['trajectory_server']['duration_s'] == DURATION_S
    assert params['experiment']['iterations'] == ITERATIONS
    assert 'commit' in params['git'] and params['versions']['python']
    assert sorted(p.name for p in (run_dir / 'learner').glob('trial_*.npz')) == \
        [f'trial_{k:04d}.npz' for k in range(ITERATIONS + 1)]


def test_bags_hold_every_sample_and_match_the_summary(run_dir: Path) -> None:
    summary = json.loads((run_dir / 'summary.json').read_text())
    trials = summary['trials']
    assert [t['k'] for t in trials] == list(range(ITERATIONS + 1))
    assert [t['phase'] for t in trials] == ['pd', 'lffc'] + ['ilc'] * (ITERATIONS - 1)
    assert summary['n_samples'] == N
    for row in trials:
        mcap_path = _mcap_file(run_dir / 'bags' / f'trial_{row["k"]:04d}')
        states = _decoded(mcap_path, '/slider/state')
        commands = _decoded(mcap_path, '/slider/command')
        stamps = {s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states}
        assert len(stamps) == N + 1, 'every state n = 0..N, none lost'
        # the plant resends state 0 every 0.2 s until the controller has armed (it may get
        # Δu_k after the orchestrator did): those copies are recorded too, nothing else repeats
        assert len(states) == row['states_recorded']
        zero_copies = sum(1 for s in states if s.header.stamp.sec == 0
                          and s.header.stamp.nanosec == 0)
        assert len(states) - (N + 1) == zero_copies - 1, (len(states), zero_copies)
        assert len(commands) == N == row['commands_recorded']
        phase = ['pd', 'lffc', 'ilc'].index(row['phase'])   # TrialData.PHASE_*
        assert [(m.trial, m.phase) for m in _decoded(mcap_path, '/trial/start')] == \
            [(row['k'], phase)]
        assert [(m.trial, m.phase) for m in _decoded(mcap_path, '/ilc/trial_data')] == \
            [(row['k'], phase)]
        ff_tags = {m.trial for m in _decoded(mcap_path, '/ilc/feedforward')}
        assert {row['k'], row['k'] + 1} <= ff_tags
        e = _error_from_mcap(mcap_path)
        np.testing.assert_allclose(np.max(np.abs(e)), row['max_abs_error_m'], rtol=1e-9)
        np.testing.assert_allclose(np.sqrt(np.mean(e * e)), row['rms_error_m'], rtol=1e-9)
        np.testing.assert_allclose(np.sum(np.abs(e)), row['sum_abs_error_m'], rtol=1e-9)
    assert trials[-1]['max_abs_error_m'] < trials[0]['max_abs_error_m']
    assert trials[-1]['sum_abs_error_m'] < trials[0]['sum_abs_error_m']


def test_rosbag2_metadata_names_mcap_and_ros2msg_schemas(run_dir: Path) -> None:
    from mcap.reader import make_reader
    bag = run_dir / 'bags' / 'trial_0000'
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap'
    assert meta['version'] == 9
    assert meta['relative_file_paths'] == [_mcap_file(bag).name]
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/slider/state']['topic_metadata']['type'] == 'sensor_msgs/msg/JointState'
    assert topics['/slider/command']['message_count'] == N
    assert topics['/reference']['topic_metadata']['type'] == \
        'trajectory_msgs/msg/JointTrajectory'
    assert 'transient_local' in str(topics['/reference']['topic_metadata']['offered_qos_profiles'])
    with open(_mcap_file(bag), 'rb') as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    schemas = {s.name: s for s in summary.schemas.values()}
    for name in ('sensor_msgs/msg/JointState', 'trajectory_msgs/msg/JointTrajectory',
                 'ilc_interfaces/msg/TrialData', 'ilc_interfaces/msg/Feedforward',
                 'ilc_interfaces/msg/TrialStart', 'ilc_interfaces/msg/LearnerStatus'):
        assert schemas[name].encoding == 'ros2msg'
        assert schemas[name].data  # the definition is embedded
    # the nested definitions travel inside the TrialData schema
    text = schemas['ilc_interfaces/msg/TrialData'].data.decode()
    for nested in ('MSG: ilc_interfaces/Signal', 'MSG: ilc_interfaces/LockstepHealth',
                   'MSG: std_msgs/Header'):
        assert nested in text, nested
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}


def test_bags_decode_with_a_typestore_fed_only_from_their_own_schemas(run_dir: Path) -> None:
    """Every trial bag's trial data decodes with an EMPTY rosbags typestore that is
    given nothing but the bag's embedded ros2msg schemas; its figures are the run's.
    """
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    summary = json.loads((run_dir / 'summary.json').read_text())
    for row in summary['trials']:
        store = get_typestore(Stores.EMPTY)
        with open(_mcap_file(run_dir / 'bags' / f'trial_{row["k"]:04d}'), 'rb') as handle:
            reader = make_reader(handle)
            for schema in reader.get_summary().schemas.values():
                store.register(get_types_from_msg(schema.data.decode(), schema.name))
            (data,) = [store.deserialize_cdr(m.data, s.name) for s, _c, m in
                       reader.iter_messages(topics=['/ilc/trial_data'])]
        signals = {s.name: s for s in data.signals}
        assert signals['e'].unit == 'm' and data.health.valid and data.samples == N
        assert float(np.max(np.abs(signals['e'].values))) == pytest.approx(
            row['max_abs_error_m'], rel=1e-12)


def _run_one_trial(tmp_path: Path, setting: str) -> tuple[Path, subprocess.CompletedProcess]:
    """run_experiment.py --iterations 1 with one --set (for runs refused up front)."""
    run = tmp_path / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--run-dir', str(run),
         '--set', setting, '--iterations', '1'],
        env=env, capture_output=True, text=True, timeout=60)
    return run, proc


def test_flagged_ilc_design_is_refused_before_any_trial(tmp_path: Path) -> None:
    """The paper's law without lead fails the sampled learning circle (2.08 at
    Nyquist): the orchestrator refuses it with exit code 2 (the node processes, started
    while it analysed, are stopped) and leaves the analysis (text + Nyquist plot) in the
    run folder; no trial runs.
    """
    run, proc = _run_one_trial(tmp_path, 'ilc_learner.lead_samples=0')
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert 'refused' in proc.stdout and '--allow-unsafe-design' in proc.stdout
    assert 'FLAGGED' in (run / 'convergence.txt').read_text()
    assert (run / 'convergence.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert not (run / 'bags').exists() or not any((run / 'bags').iterdir())
    assert not (run / 'summary.json').exists()


def test_summary_splits_the_start_error(run_dir: Path) -> None:
    """The printer reference starts at rest at the plant's initial position: no
    warning, and the start window holds only a small part of the error.
    """
    summary = json.loads((run_dir / 'summary.json').read_text())
    start = summary['reference_start']
    assert start['at_rest'] is True and start['problems'] == []
    assert start['plant_initial_position_m'] == 0.0 and start['velocity_mps'] == 0.0
    rows = summary['start_error']
    assert [r['k'] for r in rows] == [t['k'] for t in summary['trials']]
    for row, trial in zip(rows, summary['trials']):
        assert row['window_s'] == 0.2
        assert max(row['max_abs_error_start_m'], row['max_abs_error_rest_m']) == \
            pytest.approx(trial['max_abs_error_m'], rel=1e-12)
    assert rows[0]['max_abs_error_start_m'] < 0.01 * rows[0]['max_abs_error_rest_m']


def test_misspelt_parameter_is_refused_before_anything_starts(tmp_path: Path) -> None:
    """--set with a typo (lead_sample) would be ignored by rclpy: it is checked against
    the learner's ParamSpecs and refused (exit 2), naming the key and the near match,
    before a run folder exists.
    """
    run, proc = _run_one_trial(tmp_path, 'ilc_learner.lead_sample=0')
    assert proc.returncode == 2, proc.stdout + proc.stderr
    text = ' '.join(proc.stdout.split())
    assert 'nodes.ilc_learner.lead_sample: unknown parameter (did you mean lead_samples?)' in text
    assert not run.exists()


@pytest.mark.parametrize('settings, message', [
    (['trajectory_server.dt_s=0.002', 'slider_sim.dt_s=0.001'],
     'nodes.trajectory_server.dt_s: dt_s is shared by trajectory_server, slider_sim: '
     'set it once under shared:'),
    (['pd_controller.current_limit_a=5.0'],
     'nodes.pd_controller.current_limit_a: current_limit_a is shared by slider_sim, '
     'pd_controller, ilc_learner'),
], ids=['dt_s', 'current_limit_a'])
def test_shared_quantities_set_for_one_node_are_refused_at_start(
        tmp_path: Path, settings: list[str], message: str) -> None:
    """dt_s is declared by two nodes, current_limit_a by three: two different values
    would stall a trial until its deadline (dt) or let the controller refuse what the
    learner sends (limit). They are set once (shared:); one node's is refused with exit
    2; no node starts.
    """
    run = tmp_path / 'run'
    args = [a for s in settings for a in ('--set', s)]
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--run-dir', str(run),
         '--iterations', '1', *args],
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'),
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert message in ' '.join(proc.stdout.split())
    assert not run.exists()
