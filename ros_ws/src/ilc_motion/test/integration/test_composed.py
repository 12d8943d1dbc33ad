"""The composed lockstep host (slider_sim + pd_controller in one process) against the
two separate processes: the same trial data to the digit, each node with its own
name and parameters; and ``run_experiment.py --composed`` end to end.

Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip('rclpy')

from ilc_motion import bags  # noqa: E402
from ilc_motion.composed import ComposedSpec, compose_specs  # noqa: E402
from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_interfaces.msg import Feedforward, TrialData, TrialStart  # noqa: E402
from test_nodes import (DT, PD, SIM, STARTUP_S, TRAJ, Probe, default_simulation,  # noqa: E402
                        exits_with_error, spec, wait_matched)

from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from ilc_motion_common.messages import feedforward_message  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
N = 1000
SIM_PARAMS = dict(disturbance_start_s=0.5, noise_std_m=1e-6, noise_seed=7)
PD_PARAMS = dict(kp_a_per_m=250.0)  # not the default: shows it reached pd_controller


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def _trial(probe: Probe, start, log_text, k: int = 0) -> dict[str, np.ndarray]:
    """Run trial k once the controller holds the reference and Δu_k (its log says so)."""
    wait_until(lambda: 'reference: 1000 samples' in log_text()
               and f'feed-forward tagged {k}: 1000 values' in log_text(), STARTUP_S,
               what='the controller to get the reference and the feed-forward')
    with probe.cond:
        probe.msgs[topics.TRIAL_DATA].clear()
    start.publish(trial_start_msg(k, 0))
    return probe.wait_for(lambda: probe.trial(k), 30.0, f'trial data {k}')


def test_composed_trial_equals_separate_processes(launch_node, probe: Probe) -> None:
    from ilc_controller.pd import PDController
    from ilc_controller.closed_loop import simulate_closed_loop
    from trajectory_server.profiles import printer_profile
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    ff_pub = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    delta_u = 0.05 * np.sin(np.arange(N) * DT * 2 * math.pi * 3.0)
    ff_pub.publish(feedforward_message(0, delta_u))
    launch_node(spec(TRAJ, duration_s=1.0))

    # 1. one process per node
    sim = launch_node(spec(SIM, **SIM_PARAMS))
    pd = launch_node(spec(PD, **PD_PARAMS))
    wait_matched(start, 2)
    separate = _trial(probe, start, pd.log_text)
    for proc in (pd, sim):
        assert proc.stop() == 0, proc.log_text()
    wait_until(lambda: start.get_subscription_count() == 0, STARTUP_S,
               what='the separate nodes to leave the graph')

    # 2. the same two nodes in one process
    host_spec = compose_specs([spec(SIM, **SIM_PARAMS), spec(PD, **PD_PARAMS)],
                              {'slider_sim': SIM_PARAMS, 'pd_controller': PD_PARAMS})
    assert [s.name for s in host_spec] == ['lockstep_host']
    host = launch_node(host_spec[0])
    wait_matched(start, 2)
    wait_until(lambda: {'slider_sim', 'pd_controller'} <= set(probe.node.get_node_names()),
               STARTUP_S, what='both nodes of the host in the graph')
    assert 'lockstep_host' not in probe.node.get_node_names()
    composed = _trial(probe, start, host.log_text)

    assert sorted(composed) == sorted(separate)
    for name, values in separate.items():
        np.testing.assert_array_equal(composed[name], values, err_msg=name)
    expected = simulate_closed_loop(default_simulation(**SIM_PARAMS),
                                    printer_profile(dt=DT, duration_s=1.0),
                                    PDController(250.0, 4.10), delta_u, trial=0)
    for name in ('t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u'):
        np.testing.assert_allclose(composed[name], expected[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    assert host.stop() == 0, host.log_text()


def test_hosted_nodes_hand_over_samples_in_process_and_still_publish_them(
        launch_node, probe: Probe) -> None:
    """The composed controller takes its states, and the plant its commands, from each
    other in the process: neither subscribes to them over DDS (a foreign publisher on
    those topics reaches neither), yet every state and command is published on its
    topic for other nodes: an outside listener gets all N + 1 states and N commands,
    the trial's own values.
    """
    from sensor_msgs.msg import JointState
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    probe.listen(topics.SLIDER_STATE, JointState, qos.SAMPLE_WRITER)
    probe.listen(topics.SLIDER_COMMAND, JointState, qos.STREAM)
    ff_pub = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    ff_pub.publish(feedforward_message(0, np.zeros(N)))
    launch_node(spec(TRAJ, duration_s=1.0))
    host_spec, = compose_specs([spec(SIM), spec(PD)], {})
    host = launch_node(host_spec)
    wait_matched(start, 2)
    node = probe.node

    def nodes_on(topic: str, kind: str) -> set[str]:
        info = (node.get_publishers_info_by_topic if kind == 'pub' else
                node.get_subscriptions_info_by_topic)(topic)
        return {i.node_name for i in info}
    wait_until(lambda: nodes_on(topics.SLIDER_STATE, 'pub') == {'slider_sim'}
               and nodes_on(topics.SLIDER_COMMAND, 'pub') == {'pd_controller'}, STARTUP_S,
               what="the host's stream publishers, by node name")
    data = _trial(probe, start, host.log_text)
    # checked after the trial, long after the host's endpoints were discovered
    assert nodes_on(topics.SLIDER_STATE, 'sub') == {'test_probe'}
    assert nodes_on(topics.SLIDER_COMMAND, 'sub') == {'test_probe'}
    received = probe.wait_for(
        lambda: len(probe.msgs[topics.SLIDER_STATE]) > N
        and len(probe.msgs[topics.SLIDER_COMMAND]) >= N
        and (list(probe.msgs[topics.SLIDER_STATE]), list(probe.msgs[topics.SLIDER_COMMAND])),
        10.0, 'every state and command on the topics')
    states, commands = received

    def by_stamp(msgs, field: str) -> dict[int, float]:
        return {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec:
                getattr(m, field)[0] for m in msgs}
    # (the last state may come twice: resent while the trial's end is unknown)
    positions, currents = by_stamp(states, 'position'), by_stamp(commands, 'effort')
    assert sorted(positions) == [n * 1_000_000 for n in range(N + 1)]
    assert sorted(currents) == [n * 1_000_000 for n in range(N)]
    np.testing.assert_array_equal([positions[n * 1_000_000] for n in range(N)], data['y'])
    np.testing.assert_array_equal([currents[n * 1_000_000] for n in range(N)], data['u'])
    assert host.stop() == 0, host.log_text()


def test_a_parameter_for_both_nodes_that_one_lacks_exits_1(launch_node) -> None:
    """Host-level parameters reach both nodes: one only the plant knows is refused by
    the controller, with a clear message naming it.
    """
    host = ComposedSpec('ilc_composition', 'lockstep_host', 'lockstep_host',
                        parameters={'mass_kg': 0.4})
    exits_with_error(launch_node(host), 'unknown parameter(s): mass_kg')


# -- the orchestrator -------------------------------------------------------------------

@pytest.fixture(scope='module')
def run_pair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The same 1 s, 2-iteration experiment (LFFC trial 1 included), separate and composed."""
    base = tmp_path_factory.mktemp('composed')
    config = {'name': 'pair', 'iterations': 2, 'trial_timeout_s': 30.0,
              'ready_timeout_s': 30.0, 'lffc_trials': 1,
              'nodes': {'trajectory_server': {'profile': 'printer', 'duration_s': 1.0},
                        'slider_sim': {'disturbance_start_s': 0.5, 'noise_std_m': 1e-7}}}
    path = base / 'experiment.yaml'
    path.write_text(yaml.safe_dump(config))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_STATIC_PEERS', None)
    runs = {}
    for mode, extra in (('separate', []), ('composed', ['--composed'])):
        runs[mode] = base / mode
        proc = subprocess.run(
            [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--config', str(path),
             '--run-dir', str(runs[mode]), *extra],
            env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, f'{mode} run failed:\n{proc.stdout}\n{proc.stderr}'
    return runs


def test_run_experiment_composed_gives_the_same_trials_and_bags(run_pair) -> None:
    sep, comp = run_pair['separate'], run_pair['composed']
    pids = json.loads((comp / 'processes.json').read_text())['nodes']
    assert sorted(pids) == ['ilc_learner', 'lockstep_host', 'trajectory_server']
    log = (comp / 'logs' / 'lockstep_host.log').read_text()
    assert '[slider_sim]: ready' in log and '[pd_controller]: ready' in log
    assert yaml.safe_load((comp / 'params.yaml').read_text())['experiment']['composed']
    rows = {m: json.loads((run_pair[m] / 'summary.json').read_text())['trials']
            for m in run_pair}
    figures = ('k', 'max_abs_error_m', 'rms_error_m', 'sum_abs_error_m', 'states_distinct',
               'commands_recorded', 'bag_complete')
    assert [[r[f] for f in figures] for r in rows['composed']] == \
        [[r[f] for f in figures] for r in rows['separate']]
    for k in range(3):
        a, b = (bags.open_bag(run / 'bags' / f'trial_{k:04d}') for run in (sep, comp))
        for read in (bags.read_states, bags.read_commands):
            x, y = read(a), read(b)
            np.testing.assert_array_equal(x.stamp_ns, y.stamp_ns)
            for field in ('y', 'v', 'effort') if read is bags.read_states else ('current',):
                np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
        ka, da = bags.read_trial_data(a)
        kb, db = bags.read_trial_data(b)
        assert ka == kb == k and sorted(da) == sorted(db)
        for name in da:
            np.testing.assert_array_equal(da[name], db[name], err_msg=f'{k} {name}')


# -- a composed host that dies mid-trial --------------------------------------------------

def test_composed_host_killed_mid_trial_is_restarted_and_the_trial_rerun(tmp_path: Path) -> None:
    """SIGKILL lockstep_host half-way through trial 2: the orchestrator restarts it
    (waiting for both hosted nodes' new endpoints), sets the bag aside, runs trial 2
    again, and the run learns what the uninterrupted separate-process run learns.
    """
    from rich.console import Console
    from test_orchestrator_faults import (N as FAULT_N, assert_same_learning_as_baseline,
                                          died_event, experiment, run_in_process)
    from ilc_motion.orchestrator import ExperimentConfig, Orchestrator
    baseline = tmp_path / 'baseline'
    run_in_process(baseline)
    killed: dict[str, float] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 2 and not killed:
            wait_until(lambda: orch.recorder.bag_count('slider/state') >= FAULT_N // 2, 15.0,
                       poll_s=0.002, what='half of trial 2')
            orch.processes['lockstep_host'].kill()
            killed['t'] = time.monotonic()

    raw = experiment()
    nodes = raw.pop('nodes')
    run = tmp_path / 'run'
    orch = Orchestrator(ExperimentConfig(**raw, nodes=nodes, composed=True), run_dir=run,
                        console=Console(width=120, highlight=False), on_event=on_event)
    orch.run()
    assert died_event(orch, 'lockstep_host')['trial'] == 2
    assert orch.restarts == {'lockstep_host': 1}
    assert orch.aborted_bags == ['bags/trial_0002_aborted']
    # the restarted controller may answer a resent state 0 twice: a duplicate command,
    # not a lost or extra sample (issue 7, fault 5)
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)
