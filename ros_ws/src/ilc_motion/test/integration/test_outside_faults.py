"""Faults from outside the graph (issue 7): a paused process, a foreign node that
publishes on the graph's topics, a restarted controller.

Each test runs the short orchestrated experiment of test_orchestrator_faults (1 s
trials, 5 trials) and injects the fault at an exact protocol point through the
orchestrator's ``on_event`` hook; the run must end as an uninterrupted one: same
figures, same final Δu, complete bags. The foreign node is a plain rclpy node in
the run's domain (its own context), as any other process on the machine could be.
"""
from __future__ import annotations

import array
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion.orchestrator import Orchestrator  # noqa: E402
from test_experiment import _decoded, _mcap_file  # noqa: E402
# baseline: the uninterrupted run, a fixture shared with test_orchestrator_faults
from test_orchestrator_faults import (N, assert_same_learning_as_baseline,  # noqa: E402,F401
                                      baseline, run_in_process, summary)

PAUSE_S = 25.0  # longer than Fast DDS's 20 s participant lease


def _half_of_trial(orch: Orchestrator, k: int) -> None:
    wait_until(lambda: orch.recorder.bag_count('slider/state') >= N // 2, 15.0,
               poll_s=0.002, what=f'half of trial {k}')


def test_plant_paused_longer_than_the_dds_lease_resumes(baseline: Path,
                                                        tmp_path: Path) -> None:
    """SIGSTOP slider_sim for 25 s in the middle of trial 2, then SIGCONT: the trial
    finishes with the uninterrupted run's figures and complete bags. When DDS drops a
    message while it re-matches the endpoints after the lease, the plant's stall resend
    ends the wait (before the fix it stayed stuck with equal state and command counts and
    failed at the trial deadline); whether a message is dropped depends on timing
    (seen in some runs, not all).
    """
    paused: dict[str, float] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 2 and not paused:
            _half_of_trial(orch, k)
            pid = orch.processes['slider_sim'].pid
            os.killpg(pid, signal.SIGSTOP)
            paused['t'] = time.monotonic()
            time.sleep(PAUSE_S)  # the fault itself: the process is stopped this long
            os.killpg(pid, signal.SIGCONT)

    run = tmp_path / 'run'
    orch = run_in_process(run, on_event, trial_timeout_s=PAUSE_S + 30.0)
    assert paused
    assert not orch.restarts and not orch.aborted_bags and not orch.incomplete_bags
    # The pause may end trial 2 early or fall between trials 2 and 3 (the recorder, which
    # the hook watches, lags the plant): then trial/start 3, sent while DDS re-matched the
    # plant, is lost and sent again.
    assert {e['event'] for e in orch.events} <= {'trial_start_resent'}
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)


def test_controller_paused_past_the_trial_deadline_reruns_the_trial(
        baseline: Path, tmp_path: Path) -> None:
    """pd_controller stopped for longer than trial_timeout_s: the trial stalls, its bag
    is set aside and the trial runs again (before the fix it failed the run with exit 1).
    """
    paused: dict[str, Any] = {}
    timeout_s = 8.0

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 2 and not paused:
            _half_of_trial(orch, k)
            pid = orch.processes['pd_controller'].pid
            os.killpg(pid, signal.SIGSTOP)
            paused['t'] = time.monotonic()
            # resumed by a thread once the orchestrator has given up on this run of trial 2
            threading.Timer(timeout_s + 2.0, os.killpg, (pid, signal.SIGCONT)).start()

    run = tmp_path / 'run'
    orch = run_in_process(run, on_event, trial_timeout_s=timeout_s)
    # the run resumed by the first rerun, or (seen once in 3 runs: the resumed controller
    # worked through its backlog during the first rerun) by the second
    events = [e['event'] for e in orch.events]
    reruns = orch.trial_reruns.get(2, 0)
    assert list(orch.trial_reruns) == [2] and 1 <= reruns <= 2, orch.trial_reruns
    assert events.count('trial_stalled') == events.count('trial_rerun') == reruns, events
    assert set(events) <= {'trial_stalled', 'trial_rerun', 'trial_start_resent'}, events
    assert orch.aborted_bags == ['bags/trial_0002_aborted', 'bags/trial_0002_aborted_2'][:reruns]
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)


@pytest.fixture(scope='module')
def lffc_baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted run with an LFFC trial 1 (``lffc_trials: 1``)."""
    run = tmp_path_factory.mktemp('lffc_baseline') / 'run'
    orch = run_in_process(run, lffc_trials=1)
    assert not orch.events and not orch.incomplete_bags
    return run


@pytest.mark.parametrize('k, phase', [(1, 'lffc'), (3, 'ilc')], ids=['lffc', 'ilc'])
def test_plant_paused_past_the_trial_deadline_gives_a_rerun_that_repeats(
        request: pytest.FixtureRequest, tmp_path: Path, k: int, phase: str) -> None:
    """SIGSTOP slider_sim at 0.8 of trial k (the LFFC trial 1, the ILC trial 3)
    for 12 s, longer than trial_timeout_s (8 s), then SIGCONT: trial k is rerun and every figure of
    the run (max|e| and RMS of every trial, the final Δu) equals the uninterrupted
    run's. An early main started the LFFC rerun from the aborted attempt's adapted
    parameters and took the aborted attempt's late states in the rerun (trial 1 rerun
    twice at 9.93e-4 m instead of 2.476e-3 m, 4 of 5 trials off). Now each sample names
    its attempt (the trial/start's seq): a late one is dropped and counted.
    """
    lffc_trials = 1 if phase == 'lffc' else 0
    baseline = request.getfixturevalue('lffc_baseline' if lffc_trials else 'baseline')
    paused: dict[str, Any] = {}
    timeout_s = 8.0

    def on_event(event: str, j: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and j == k and not paused:
            # at 0.8 N: the printer reference moves (and the LFFC adapts) late in the trial
            wait_until(lambda: orch.recorder.bag_count('slider/state') >= 4 * N // 5, 15.0,
                       poll_s=0.002, what=f'0.8 of trial {j}')
            pid = orch.processes['slider_sim'].pid
            os.killpg(pid, signal.SIGSTOP)
            paused['pid'] = pid
            # resumed by a thread once the orchestrator has given up on this attempt
            timer = paused['timer'] = threading.Timer(timeout_s + 4.0, os.killpg,
                                                      (pid, signal.SIGCONT))
            timer.start()

    run = tmp_path / 'run'
    try:
        orch = run_in_process(run, on_event, trial_timeout_s=timeout_s,
                              lffc_trials=lffc_trials)
    finally:
        if 'timer' in paused:
            paused['timer'].join()
    events = [e['event'] for e in orch.events]
    assert list(orch.trial_reruns) == [k] and orch.trial_reruns[k] >= 1, orch.trial_reruns
    assert set(events) <= {'trial_stalled', 'trial_rerun', 'trial_start_resent'}, events
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)
    rows, rows0 = summary(run)['trials'], summary(baseline)['trials']
    assert rows[k]['phase'] == phase
    for name in ('max_abs_error_m', 'rms_error_m'):
        assert [r[name] for r in rows] == [r[name] for r in rows0], name
    # the aborted attempt's late samples were dropped (by the controller or the plant)
    pd_log = (run / 'logs' / 'pd_controller.log').read_text(errors='replace')
    sim_log = (run / 'logs' / 'slider_sim.log').read_text(errors='replace')
    assert 'dropped a state of attempt' in pd_log or 'dropped a command of attempt' in sim_log


def test_restarted_controller_gives_no_false_lost_samples_alarm(
        baseline: Path, tmp_path: Path) -> None:
    """Kill pd_controller mid-trial: it is restarted and the trial reruns. A resent state
    0 answered twice is a duplicate, not a lost sample: no incomplete bag (before the fix it
    reported 'incomplete: 10001 commands' and exited 3).
    """
    killed: dict[str, bool] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 2 and not killed:
            _half_of_trial(orch, k)
            orch.processes['pd_controller'].kill()
            killed['yes'] = True

    run = tmp_path / 'run'
    orch = run_in_process(run, on_event)
    assert orch.restarts == {'pd_controller': 1}
    assert orch.incomplete_bags == []
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)


# -- a foreign node on the graph ------------------------------------------------------------

class Intruder:
    """A node of another process's making in the run's domain, named 'intruder'."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        from ilc_interfaces.msg import Feedforward, TrialStart

        from ilc_motion_common import qos, topics
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('intruder', context=self.context)
        self.ff = self.node.create_publisher(Feedforward, topics.FEEDFORWARD,
                                             qos.LATCHED)
        self.start = self.node.create_publisher(TrialStart, topics.TRIAL_START,
                                                qos.STREAM)
        # the stream writers' own QoS: the recorder's transient-local readers match it
        self.command = self.node.create_publisher(JointState, topics.SLIDER_COMMAND,
                                                  qos.SAMPLE_WRITER)
        self.state = self.node.create_publisher(JointState, topics.SLIDER_STATE,
                                                qos.SAMPLE_WRITER)
        self.genuine: list[Any] = []   # the learner's feed-forwards, as received
        self.node.create_subscription(Feedforward, topics.FEEDFORWARD,
                                      self.genuine.append, qos.LATCHED)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def matched(self) -> bool:
        """Matched with the controller, the orchestrator and the recorder (feed-forward),
        the plant, the controller and the recorder (start), the plant and the recorder
        (command), the controller and the recorder (state).
        """
        return (self.ff.get_subscription_count() >= 3 and self.start.get_subscription_count()
                >= 3 and self.command.get_subscription_count() >= 2
                and self.state.get_subscription_count() >= 2)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_a_foreign_node_cannot_steer_the_machine(baseline: Path, tmp_path: Path) -> None:
    """Between Δu_2 and trial/start 2 a foreign node publishes: a well-formed 1e6 A
    feed-forward tagged 2; the learner's own Δu_2 message copied with 1e6 A in it; a
    feed-forward tagged 3; trial/start 4294967295; and, during trial 2, commands of
    1e3 A with the current stamps and untagged states of 1 m naming trial 2, both with
    the stream writers' QoS (sent while the plant is stopped, so that the trial runs when
    they arrive). Each is refused and logged with the sender; the run ends
    as the uninterrupted one (an early main applied the 1e6 A: max|e| 5e3 m), and no
    foreign message is in a bag (the recorder used to record the states, the commands
    and the feed-forwards: the report then said max|e| 1 m).
    """
    from sensor_msgs.msg import JointState

    from ilc_motion_common.graph_guard import trial_start_msg
    from ilc_motion_common.messages import feedforward_message
    state: dict[str, Any] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_done' and k == 1:      # Δu_2 is out, trial/start 2 is not
            intruder = state['intruder'] = Intruder(orch._lease.domain_id)
            wait_until(intruder.matched, 15.0, what='the intruder matched')
            # rmw_fastrtps names an endpoint's node from ros_discovery_info, which can lag
            # the endpoint itself: wait until the graph names the intruder
            wait_until(lambda: 'intruder' in orch._control.node_names_on('ilc/feedforward',
                                                                          'pub'),
                       15.0, what="the intruder's name in the graph")
            wait_until(lambda: any(m.trial == 2 for m in intruder.genuine), 10.0,
                       what="the learner's Δu_2")
            forged = next(m for m in intruder.genuine if m.trial == 2)   # its tag kept
            forged.values = array.array('d', np.full(N, 1e6).tobytes())
            pd_log = orch.processes['pd_controller'].log_text
            # one at a time: the latched topics keep one message (depth 1)
            for i, msg in enumerate((feedforward_message(2, np.full(N, 1e6)), forged,
                                     feedforward_message(3, np.full(N, 1e6))),
                                    start=1):
                intruder.ff.publish(msg)
                wait_until(lambda i=i: pd_log().count('REFUSED ilc/feedforward') >= i, 15.0,
                           what=f'the controller to refuse feed-forward {i}')
            intruder.start.publish(trial_start_msg(4294967295, 1 << 31))
            sim_log = orch.processes['slider_sim'].log_text
            wait_until(lambda: 'REFUSED trial/start' in pd_log()
                       and 'REFUSED trial/start' in sim_log(), 15.0,
                       what='the controller and the plant to refuse the trial/start')
        elif event == 'trial_started' and k == 2 and 'intruder' in state:
            _half_of_trial(orch, k)
            # the plant held still, so that the trial is still running when the forged
            # states reach the controller (a 1 s trial can end before they arrive)
            pid = orch.processes['slider_sim'].pid
            os.killpg(pid, signal.SIGSTOP)
            try:
                for n in range(N // 2, N // 2 + 20):
                    cmd = JointState(name=['slider_motor'], effort=[1e3])
                    cmd.header.stamp.nanosec = n * 1_000_000
                    state['intruder'].command.publish(cmd)
                    forged = JointState(name=['slider'], position=[1.0], velocity=[0.0],
                                        effort=[0.0])
                    forged.header.stamp.nanosec = n * 1_000_000
                    forged.header.frame_id = '2'
                    state['intruder'].state.publish(forged)
                pd_log = orch.processes['pd_controller'].log_text
                wait_until(lambda: 'REFUSED slider/state' in pd_log(), 10.0,
                           what='the controller to refuse the forged states')
            finally:
                os.killpg(pid, signal.SIGCONT)

    run = tmp_path / 'run'
    try:
        orch = run_in_process(run, on_event)
    finally:
        if 'intruder' in state:
            state['intruder'].close()
    assert orch.foreign_feedforward_trials == [] and not orch.events
    pd_log = (run / 'logs' / 'pd_controller.log').read_text(errors='replace')
    sim_log = (run / 'logs' / 'slider_sim.log').read_text(errors='replace')
    assert 'intruder (gid' in pd_log  # the sender is named
    assert 'REFUSED trial/start' in sim_log and 'REFUSED trial/start' in pd_log
    assert 'REFUSED slider/state' in pd_log
    # the plant refused or ignored every foreign command (none of 1e3 A was integrated)
    for k in range(5):
        mcap = _mcap_file(run / 'bags' / f'trial_{k:04d}')
        efforts = [m.effort[0] for m in _decoded(mcap, '/slider/state')]
        assert max(abs(f) for f in efforts) < 100.0, k   # force km·i [N]
        feedforwards = _decoded(mcap, '/ilc/feedforward')
        assert feedforwards and all(np.max(np.abs(m.values)) < 1e3 for m in feedforwards), k
    # no foreign state, command or feed-forward in a bag: exactly the baseline's counts
    assert_same_learning_as_baseline(run, baseline, exact_bags=True)
    rows = {r['k']: r for r in summary(run)['trials']}
    assert rows[2]['messages_refused'] >= 40, rows[2]   # 20 states + 20 commands


# -- a node with the key sends a second Δu --------------------------------------------------

SENDER = Path(__file__).with_name('keyed_feedforward_sender.py')


@pytest.mark.parametrize('mode, value', [('offset', 5.0), ('fill', 1e6)],
                         ids=['plus_5A', '1e6A'])
def test_a_second_different_feedforward_with_the_key_is_refused(
        baseline: Path, tmp_path: Path, mode: str, value: float) -> None:
    """A separate process that holds the graph key sends a second, different, correctly
    tagged Δu_2 a few ms after the learner's: the learner's + 5 A, or 1e6 A everywhere.
    The first valid Δu_2 stands in the controller (an early main applied the 9 A, logged
    at INFO: trial 2 at 5.0e-2 m and trials 3, 4 learned from it); the 1e6 A one is
    refused by the current limit; the orchestrator's verdict goes by the learner's store
    (an early main kept the last Δu that arrived: a false exit 4 for the 1e6 A). Every
    figure equals the uninterrupted run's, no event; with + 5 A the controller's WARN
    names the sender and its /diagnostics status of trial 2 counts one refusal; the
    bags hold the applied Δu_2 only.
    """
    import ast
    import subprocess
    import sys
    state: dict[str, Any] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_data' and k == 1:     # before the learner publishes Δu_2
            state['sender'] = subprocess.Popen(
                [sys.executable, str(SENDER), str(orch._lease.domain_id),
                 str(orch.run_dir / 'graph.key'), '2', mode, repr(value)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        elif event == 'trial_done' and k == 1:   # Δu_2 is out, trial/start 2 is not
            sender = state['sender']
            line = sender.stdout.readline()       # blocks until it sent (or gave up)
            assert line.strip() == 'sent', line
            pd_log = orch.processes['pd_controller'].log_text
            refusal = ('REFUSED a second, different feed-forward tagged 2' if mode == 'offset'
                       else 'feed-forward tagged 2 rejected: max |Δu| 1.000e+06 A')
            wait_until(lambda: refusal in pd_log()
                       and orch._control.conflicting_feedforwards.get(2), 15.0,
                       what='the controller and the orchestrator to refuse the second Δu_2')

    run = tmp_path / 'run'
    try:
        orch = run_in_process(run, on_event)
    finally:
        sender = state.get('sender')
        out = sender.communicate(input='', timeout=20.0)[0] if sender else ''
    assert orch.foreign_feedforward_trials == [] and not orch.events, orch.events
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)
    rows, rows0 = summary(run)['trials'], summary(baseline)['trials']
    assert [r['rms_error_m'] for r in rows] == [r['rms_error_m'] for r in rows0]
    # the bag of trial 2 holds the learner's Δu_2 only
    feedforwards = [m for m in _decoded(_mcap_file(run / 'bags' / 'trial_0002'),
                                        '/ilc/feedforward') if m.trial == 2]
    assert len(feedforwards) == 1 and np.max(np.abs(feedforwards[0].values)) < 4.0
    if mode == 'offset':
        pd_log = (run / 'logs' / 'pd_controller.log').read_text(errors='replace')
        line = next(t for t in pd_log.splitlines() if 'REFUSED a second, different' in t)
        assert line.startswith('[WARN]') and 'intruder (gid' in line, line
        values = ast.literal_eval(out.split('diagnostics ', 1)[1].strip())
        assert values['feedforwards_refused'] == '1', values
