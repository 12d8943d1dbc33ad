"""Faults and bad input at node level: nothing is lost silently, nodes stay up.

The test's probe plays the plant (publishes ``slider/state`` itself) or the
controller (publishes ``ilc/trial_data``), so every fault can be injected exactly.
Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration  # noqa: E402
from ilc_motion.launcher import NodeSpec, wait_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from ilc_interfaces.msg import Feedforward, LearnerStatus, TrialData, TrialStart  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from test_nodes import (DT, DT_NS, LEARNER, PD, STARTUP_S, TRAJ, Probe,  # noqa: E402
                        exits_with_error, spec, wait_matched)
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion_common.array_codec import (FROZEN, LEARNING, Health,  # noqa: E402
                                           read_feedforward, read_trial_data)
from ilc_motion_common.messages import feedforward_message, trial_data_message  # noqa: E402
from ilc_motion_common.reference_msg import reference_to_msg  # noqa: E402

STATUS = topics.LEARNER_STATUS


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def state(n: int, y: float = 0.0, v: float = 0.0) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * DT_NS, 1_000_000_000)
    msg.name = [topics.SLIDER_JOINT]
    msg.position = [y]
    msg.velocity = [v]
    msg.effort = [0.0]
    return msg


class FakePlant:
    """The probe as the plant: publish state n, wait for command n."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        probe.listen(topics.SLIDER_COMMAND, JointState, qos.STREAM)
        probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
        self.start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
        self.states = probe.node.create_publisher(JointState, topics.SLIDER_STATE, qos.STREAM)

    def commands(self, n: int) -> list[JointState]:
        return [m for m in self.probe.msgs[topics.SLIDER_COMMAND]
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == n * DT_NS]

    def wait_matched(self) -> None:
        wait_matched(self.start, 1)
        wait_matched(self.states, 1)

    def step(self, n: int, y: float = 0.0, v: float = 0.0, count: int = 1) -> JointState:
        """Publish state n and wait for the ``count``-th command stamped n."""
        self.states.publish(state(n, y, v))
        return self.probe.wait_for(lambda: len(self.commands(n)) >= count
                                   and self.commands(n)[count - 1], 10.0, f'command {n}')

    def first_state(self) -> list[JointState]:
        """State 0, resent (as slider_sim does) until command 0 arrives: the controller
        may get state 0 before trial/start.
        """
        def answered():
            cmds = self.commands(0)
            if not cmds:
                self.states.publish(state(0))
            return cmds
        self.states.publish(state(0))
        return self.probe.wait_for(answered, 10.0, 'command 0')

    def run(self, samples, y: float = 0.0) -> None:
        for n in samples:
            self.step(n, y)

    def trial_health(self, k: int) -> Health:
        """The lockstep health in the trial data of trial k."""
        def find():
            for msg in reversed(self.probe.msgs[topics.TRIAL_DATA]):
                if msg.trial == k:
                    return read_trial_data(msg).health
            return None
        return self.probe.wait_for(find, 10.0, f'trial data {k}')


def ready_controller(launch_node, probe: Probe, n: int, ff_value: float = 0.0):
    """trajectory_server (n samples) + pd_controller, Δu tagged 0 from the probe."""
    plant = FakePlant(probe)
    ff = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    ff.publish(feedforward_message(0, np.full(n, ff_value)))
    launch_node(spec(TRAJ, duration_s=n * DT))
    pd = launch_node(spec(PD))
    plant.wait_matched()
    wait_until(lambda: f'reference: {n} samples' in pd.log_text()
               and f'feed-forward tagged 0: {n} values' in pd.log_text(), STARTUP_S,
               what='the controller to get the reference and Δu_0')
    return plant, ff, pd


# ------------------------------------------------------- lockstep: lost / late states
def test_gap_in_the_states_is_reported_and_the_trial_is_not_learned(
        launch_node, probe: Probe) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    n = 200
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    probe.listen(STATUS, LearnerStatus, qos.LATCHED)
    probe.listen(topics.DIAGNOSTICS, DiagnosticArray, 10)
    plant = FakePlant(probe)
    launch_node(spec(TRAJ, duration_s=n * DT))
    learner = launch_node(spec(LEARNER))
    pd = launch_node(spec(PD))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0 from the learner')
    plant.wait_matched()
    wait_until(lambda: f'feed-forward tagged 0: {n} values' in pd.log_text(), STARTUP_S,
               what='the controller to get Δu_0')
    plant.start.publish(trial_start_msg(0, 0))
    plant.first_state()
    plant.run(range(1, 50))
    plant.step(52)                      # states 50 and 51 "lost"
    plant.run(range(53, n))
    health = plant.trial_health(0)
    assert (health.valid, health.lost) == (False, 2), health
    (diag,) = probe.wait_for(lambda: probe.msgs[topics.DIAGNOSTICS], 10.0, '/diagnostics')
    (status,) = diag.status
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.ERROR and status.name == 'pd_controller: lockstep'
    assert (values['trial'], values['phase'], values['valid'], values['lost']) == \
        ('0', 'pd', '0', '2'), values
    wait_until(lambda: 'trial 0 INVALID' in pd.log_text(), 10.0,
               what='the controller to report the invalid trial')
    log = pd.log_text()
    assert 'state 52 arrived while expecting 50: 2 state(s) lost' in log, log
    assert 'lockstep: lost 2, duplicates' in log, log
    trial = probe.wait_for(lambda: probe.trial(0), 10.0, 'trial data 0')
    assert np.all(np.isnan(trial['y'][50:52])) and np.all(np.isfinite(trial['y'][52:]))
    wait_until(lambda: 'trial data 0 rejected: the controller marked it invalid'
               in learner.log_text(), 10.0, what='the learner to reject the invalid trial')
    status = probe.wait_for(lambda: [m for m in probe.msgs[STATUS]
                                     if m.event == 'rejected_invalid_trial_0'], 10.0,
                            'learner status naming the rejected trial')
    assert (status[-1].learning_state, status[-1].next_trial) == (LEARNING, 0)
    assert probe.feedforward(1) is None, 'an invalid trial must not be learned'
    assert learner.is_running() and pd.is_running()


def test_duplicate_and_stale_states_are_counted_and_not_integrated(
        launch_node, probe: Probe) -> None:
    n = 60
    plant, _, pd = ready_controller(launch_node, probe, n)
    plant.start.publish(trial_start_msg(0, 0))
    plant.first_state()
    plant.run(range(1, 10))
    first = plant.commands(9)[0]
    again = plant.step(9, count=2)      # duplicate of the state just answered
    assert list(again.effort) == list(first.effort)
    plant.states.publish(state(3))      # stale: older than the last answered
    wait_until(lambda: 'stale state 3' in pd.log_text(), 10.0, what='the stale state')
    plant.run(range(10, n))
    health = plant.trial_health(0)
    # Duplicates: state 9, and any resend of state 0 answered before command 0 came back.
    resent = len(plant.commands(0)) - 1
    assert health == Health(True, 0, 1 + resent, 1, 0), health
    assert len(plant.commands(3)) == 1, 'a stale state must not be answered'
    assert pd.is_running()


def test_a_clean_trial_then_one_with_duplicates_keeps_the_controller_up(
        launch_node, probe: Probe) -> None:
    """Regression: the end-of-trial log line is info for a clean trial and a warning
    otherwise; rclpy refuses two severities at one call site, which killed the
    controller on the first unclean trial after a clean one.
    """
    n = 40
    plant, ff, pd = ready_controller(launch_node, probe, n)
    for k, duplicate in ((0, False), (1, True)):
        if k:
            ff.publish(feedforward_message(k, np.zeros(n)))
        plant.probe.msgs[topics.SLIDER_COMMAND].clear()
        plant.start.publish(trial_start_msg(k, 0))
        # State 0 once, after the controller armed: no resend, so trial 0 is clean.
        wait_until(lambda k=k: f'trial {k} armed' in pd.log_text(), 10.0,
                   what=f'the controller to arm trial {k}')
        plant.run(range(0, 10))
        if duplicate:
            plant.step(9, count=2)
        plant.run(range(10, n))
        health = plant.trial_health(k)
        assert health.valid, health
        assert health.dup == (1 if duplicate else 0), health
    wait_until(lambda: 'trial 1 done' in pd.log_text(), 10.0, what='the end of trial 1')
    assert pd.is_running(), pd.log_text()
    assert 'Traceback' not in pd.log_text()


def test_non_finite_or_empty_state_is_an_error_not_integrated(launch_node, probe: Probe) -> None:
    n = 30
    plant, _, pd = ready_controller(launch_node, probe, n)
    plant.start.publish(trial_start_msg(0, 0))
    plant.first_state()
    plant.run(range(1, 5))
    for bad in (state(5, y=math.nan), state(5, v=math.inf), state(5, y=-math.inf)):
        plant.states.publish(bad)
        wait_until(lambda: 'non-finite position' in pd.log_text(), 10.0,
                   what='the non-finite state error')
    empty = state(5)
    empty.position = []
    plant.states.publish(empty)
    wait_until(lambda: '0 position / 1 velocity values' in pd.log_text(), 10.0,
               what='the empty state error')
    assert not plant.commands(5), 'a bad state must not be answered'
    assert pd.is_running()
    plant.run(range(5, n), y=1e-4)
    health = plant.trial_health(0)
    assert (health.valid, health.bad, health.lost) == (True, 4, 0), health
    trial = probe.trial(0)
    assert np.all(np.isfinite(trial['y'])) and trial['y'][5] == 1e-4
    assert 'nan' in pd.log_text() and 'inf' in pd.log_text()


def test_feedforward_for_the_wrong_trial_is_ignored_until_the_right_tag(
        launch_node, probe: Probe) -> None:
    n = 20
    plant, ff, pd = ready_controller(launch_node, probe, n)
    plant.start.publish(trial_start_msg(1, 0))    # only Δu tagged 0 is there
    wait_until(lambda: 'trial 1: waiting for the feed-forward tagged 1 (have [0])'
               in pd.log_text(), 10.0, what='the controller to wait for tag 1')
    ff.publish(feedforward_message(2, np.full(n, 9.9)))
    wait_until(lambda: 'feed-forward tagged 2 held; trial 1 still waits' in pd.log_text(),
               10.0,
               what='the wrong tag to be ignored')
    plant.states.publish(state(0))          # not armed: ignored
    ff.publish(feedforward_message(1, np.full(n, 0.123)))
    wait_until(lambda: 'feed-forward tagged 1: 20 values' in pd.log_text(), 10.0,
               what='the right tag')
    cmd0 = plant.first_state()
    assert cmd0[0].effort[0] == pytest.approx(0.123)   # r = y = 0 at t = 0: u = Δu_1[0]
    plant.run(range(1, n))
    trial = probe.wait_for(lambda: probe.trial(1), 10.0, 'trial data 1')
    np.testing.assert_array_equal(trial['u_ff'], np.full(n, 0.123))
    assert pd.is_running()


def test_feedforward_for_a_future_trial_never_displaces_the_pending_one(
        launch_node, probe: Probe) -> None:
    """Issue 7, fault 3: Δu_0 is held, a Δu tagged 1 (a future trial) arrives before
    trial/start 0; trial 0 must still run with Δu_0 (it was once replaced).
    """
    n = 20
    plant, ff, pd = ready_controller(launch_node, probe, n)   # Δu_0 = 0 is held
    ff.publish(feedforward_message(1, np.full(n, 5.0)))
    wait_until(lambda: 'feed-forward tagged 1: 20 values' in pd.log_text(), 10.0,
               what='the future tag')
    plant.start.publish(trial_start_msg(0, 0))
    wait_until(lambda: 'trial 0 armed' in pd.log_text(), 10.0, what='trial 0 armed')
    cmd0 = plant.first_state()
    assert cmd0[0].effort[0] == 0.0    # Δu_0[0], not 5 A
    plant.run(range(1, n))
    trial = probe.wait_for(lambda: probe.trial(0), 10.0, 'trial data 0')
    np.testing.assert_array_equal(trial['u_ff'], np.zeros(n))
    # and trial 1 still arms with the Δu_1 held for it
    plant.start.publish(trial_start_msg(1, 0))
    wait_until(lambda: 'trial 1 armed: 20 samples, feed-forward tagged 1' in pd.log_text(),
               10.0, what='trial 1 armed')


def test_trial_start_with_an_unknown_phase_is_refused_and_excitation_applies_delta_u(
        launch_node, probe: Probe) -> None:
    """The plan's phase comes in trial/start; an unknown value is refused with the phases
    pd_controller runs, nothing armed. EXCITATION (the model-free law's extra trial)
    applies the learner's Δu_k exactly as an ILC trial.
    """
    from ilc_motion_common.array_codec import PHASE_EXCITATION
    n = 20
    plant, _, pd = ready_controller(launch_node, probe, n, ff_value=0.25)
    unknown = trial_start_msg(0, 0)
    unknown.phase = 7            # the codec refuses to build it: set on the message
    plant.start.publish(unknown)
    wait_until(lambda: 'trial/start 0 refused: phase 7 (unknown); pd_controller runs '
               '0 (pd), 1 (lffc), 2 (ilc), 3 (excitation)' in pd.log_text(), 10.0,
               what='the refusal')
    assert 'trial 0 armed' not in pd.log_text()
    plant.start.publish(trial_start_msg(0, 0, phase=PHASE_EXCITATION))
    wait_until(lambda: 'trial 0 armed: 20 samples, feed-forward tagged 0, phase excitation'
               in pd.log_text(), 10.0, what='trial 0 armed in phase excitation')
    cmd0 = plant.first_state()
    assert cmd0[0].effort[0] == pytest.approx(0.25)   # r = y = 0 at t = 0: u = Δu_0[0]
    plant.run(range(1, n))
    trial = probe.wait_for(lambda: probe.trial(0), 10.0, 'trial data 0')
    np.testing.assert_array_equal(trial['u_ff'], np.full(n, 0.25))
    assert pd.is_running()


def test_feedforward_above_the_current_limit_is_refused(launch_node, probe: Probe) -> None:
    """A feed-forward the drive cannot apply (|Δu| > current_limit_a) is refused; the
    held one stays.
    """
    n = 20
    plant, ff, pd = ready_controller(launch_node, probe, n)
    ff.publish(feedforward_message(1, np.full(n, 1e6)))
    wait_until(lambda: 'feed-forward tagged 1 rejected: max |Δu| 1.000e+06 A exceeds the '
               'current limit 10 A' in pd.log_text(), 10.0, what='the refusal')
    plant.start.publish(trial_start_msg(1, 0))
    wait_until(lambda: 'waiting for the feed-forward tagged 1 (have [0])' in pd.log_text(),
               10.0, what='trial 1 waiting')
    assert pd.is_running()


# ----------------------------------------------------------------- bad reference
def bad_references(n: int):
    good = reference_to_msg(DT, np.zeros(n), np.zeros(n), np.zeros(n))
    backwards = reference_to_msg(DT, np.zeros(n), np.zeros(n), np.zeros(n))
    backwards.points[5].time_from_start = Duration(sec=0, nanosec=2 * DT_NS)
    short = reference_to_msg(DT, np.zeros(n), np.zeros(n), np.zeros(n))
    short.points[7].velocities = []
    long = reference_to_msg(DT, np.zeros(n), np.zeros(n), np.zeros(n))
    long.points[3].accelerations = [0.0, 1.0]
    return good, [(backwards, 'time_from_start is not increasing at point 5'),
                  (short, 'point 7: needs exactly 1 position, 1 velocity and 1 acceleration'),
                  (long, 'point 3: needs exactly 1 position')]


def test_bad_reference_is_rejected_by_controller_and_learner_and_the_old_one_kept(
        launch_node, probe: Probe) -> None:
    n = 100
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    launch_node(spec(TRAJ, duration_s=n * DT))
    learner = launch_node(spec(LEARNER))
    pd = launch_node(spec(PD))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    wait_until(lambda: f'reference: {n} samples' in pd.log_text(), STARTUP_S,
               what='the controller to get the reference')
    _, cases = bad_references(37)
    pub = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
    wait_matched(pub, 2)
    for msg, message in cases:
        pub.publish(msg)
        for proc in (pd, learner):
            wait_until(lambda proc=proc, message=message:
                       f'reference rejected: {message}' in proc.log_text(),
                       10.0, what=f'{proc.spec.name} to reject: {message}')
    assert pd.is_running() and learner.is_running()
    assert 'reference: 37 samples' not in pd.log_text()
    # The previous reference (n samples) is still in force in both nodes.
    plant = FakePlant(probe)
    plant.wait_matched()
    wait_until(lambda: f'feed-forward tagged 0: {n} values' in pd.log_text(), 10.0,
               what='Δu_0 to be accepted against the old reference')
    plant.start.publish(trial_start_msg(0, 0))
    plant.first_state()
    plant.run(range(1, n))
    assert plant.trial_health(0).valid
    probe.wait_for(lambda: probe.feedforward(1), 10.0, 'Δu tagged 1 (learned on the old reference)')


# ---------------------------------------------------------------- divergence guard
def test_learner_stops_on_divergence_and_publishes_the_best_delta_u(
        launch_node, probe: Probe) -> None:
    n = 100
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    probe.listen(STATUS, LearnerStatus, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    launch_node(spec(TRAJ, duration_s=n * DT))
    learner = launch_node(spec(LEARNER, divergence_patience=3))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    wait_matched(data_pub, 1)
    rng = np.random.default_rng(3)
    # Peak errors: converge to trial 2, then grow three times in a row (diverging).
    peaks = [7e-3, 1e-3, 2e-4, 3e-4, 5e-4, 9e-4]
    applied = {}
    for k, peak in enumerate(peaks):
        du_k = probe.wait_for(lambda k=k: probe.feedforward(k), 10.0, f'Δu tagged {k}')
        applied[k] = du_k
        e = peak * np.sin(np.linspace(0.0, 3.0, n))
        e /= np.max(np.abs(e)) / peak
        u_fb = rng.standard_normal(n)
        trial = {'t': np.arange(n) * DT, 'r': np.zeros(n), 'y': -e, 'v': np.zeros(n), 'e': e,
                 'u_fb': u_fb, 'u_ff': du_k, 'u': u_fb + du_k}
        data_pub.publish(trial_data_message(k, trial, health=Health()))
    frozen = probe.wait_for(lambda: probe.feedforward(6), 10.0, 'Δu tagged 6')
    # Trial 5 was the third growth: Δu_6 is Δu_2, the Δu of the best trial (2).
    np.testing.assert_array_equal(frozen, applied[2])
    assert not np.array_equal(applied[5], applied[2])
    (ff6,) = [read_feedforward(m) for m in probe.msgs[topics.FEEDFORWARD] if m.trial == 6]
    assert (ff6.learning_state, ff6.best_trial) == (FROZEN, 2)
    log = learner.log_text()
    assert 'DIVERGENCE: max|e| grew in 3 consecutive trials' in log, log
    assert 'Learning STOPPED: publishing the best Δu so far (from trial 2' in log, log
    status = probe.wait_for(lambda: [m for m in probe.msgs[STATUS]
                                     if m.learning_state == FROZEN], 10.0, 'frozen status')
    assert (status[-1].best_trial, status[-1].frozen_at_trial) == (2, 5)
    # Further trials keep the best Δu.
    trial['u_ff'] = frozen
    data_pub.publish(trial_data_message(6, trial))
    np.testing.assert_array_equal(
        probe.wait_for(lambda: probe.feedforward(7), 10.0, 'Δu tagged 7'), applied[2])
    assert learner.is_running()


# ------------------------------------------------------------- bad configuration
MALFORMED = 'NODE:\n  ros__parameters:\n    some_value: [1.0\n'
NO_SECTION = 'NODE:\n  parameters:\n    some_value: 1.0\n'


@pytest.mark.parametrize('which', [PD, LEARNER, TRAJ, ('slider_sim', 'slider_sim')],
                         ids=lambda w: w[1])
def test_malformed_yaml_params_file_exits_1_with_a_clear_message(
        launch_node, tmp_path: Path, which) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(MALFORMED.replace('NODE', which[1]))
    proc = launch_node(NodeSpec(which[0], which[1], which[1], params_files=[path]))
    exits_with_error(proc, f'params file {path}: not valid YAML at line 4')


@pytest.mark.parametrize('text, message', [
    (NO_SECTION, 'holds a value but no ros__parameters section'),
    ('pd_controller:\n  ros__parameters:\n    kp_a_per_m: 1.0\n    kp_a_per_mm: 2.0\n',
     'unknown parameter(s): kp_a_per_mm; known: current_limit_a, graph_key_file, '
     'joint_names, kd_as_per_m, kp_a_per_m'),
    ('/**:\n  ros__parameters:\n    kd_as_per_m: fast\n',
     "kd_as_per_m = 'fast' has type string, expected double"),
], ids=['no-ros__parameters', 'unknown-key', 'wrong-type'])
def test_bad_yaml_params_file_exits_1(launch_node, tmp_path: Path, text, message) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text(text.replace('NODE', 'pd_controller'))
    proc = launch_node(NodeSpec(PD[0], PD[1], PD[1], params_files=[path]))
    exits_with_error(proc, message)


@pytest.mark.parametrize('text, message', [
    ('t,position\n0.0,0.0\n0.001,0.1,3\n0.002,0.2\n', 'row 3: expected 2 columns'),
    ('t,position\n0.0,0.0\n0.002,0.1\n0.001,0.2\n0.003,0.3\n', 'row 4: time is not increasing'),
    ('t,position\n0.0,0.0\n0.001,0.1\n0.002,0.2\n0.0035,0.3\n0.004,0.4\n',
     'row 5: non-uniform time step'),
    ('t,position\n0.0,0.0\n0.001,inf\n0.002,0.2\n', "row 3: column 'position': not finite"),
    ('0.0,0.0\n0.001,0.1\n0.002,0.2\n', 'row 1: header row required'),
    ('t,position\n0.0,0.0\n0.002,0.1\n0.004,0.2\n', 'does not match dt'),
    ('t,position\n0.0,0.0\n0.001,0.1\n', 'at least 3 data rows'),
], ids=['columns', 'non-increasing', 'non-uniform', 'inf', 'no-header', 'dt', 'too-short'])
def test_bad_csv_reference_exits_1_with_the_row(launch_node, tmp_path: Path,
                                                text, message) -> None:
    csv = tmp_path / 'ref.csv'
    csv.write_text(text)
    exits_with_error(launch_node(spec(TRAJ, profile='csv', csv_path=str(csv))), message)


def test_a_restarted_learner_stays_frozen_after_divergence(launch_node, probe: Probe,
                                                          tmp_path: Path) -> None:
    n = 50
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    store = tmp_path / 'store'
    launch_node(spec(TRAJ, duration_s=n * DT))
    learner = launch_node(spec(LEARNER, storage_dir=str(store), divergence_patience=0,
                               divergence_bound_factor=5.0))
    wait_matched(data_pub, 1)
    applied = {}
    for k, peak in enumerate([1e-3, 2e-4, 6e-3]):     # trial 2 exceeds 5 × 1e-3
        applied[k] = probe.wait_for(lambda k=k: probe.feedforward(k), STARTUP_S, f'Δu {k}')
        e = np.full(n, peak)
        u_fb = np.linspace(-1.0, 1.0, n) * (k + 1)
        trial = {'t': np.arange(n) * DT, 'r': e, 'y': np.zeros(n), 'v': np.zeros(n), 'e': e,
                 'u_fb': u_fb, 'u_ff': applied[k], 'u': u_fb + applied[k]}
        data_pub.publish(trial_data_message(k, trial))
    np.testing.assert_array_equal(
        probe.wait_for(lambda: probe.feedforward(3), 10.0, 'Δu 3'), applied[1])
    assert 'exceeds the bound' in learner.log_text()
    learner.stop()
    probe.msgs[topics.FEEDFORWARD].clear()
    again = launch_node(spec(LEARNER, storage_dir=str(store), divergence_patience=0,
                             divergence_bound_factor=5.0))
    np.testing.assert_array_equal(
        probe.wait_for(lambda: probe.feedforward(3), STARTUP_S, 'resumed Δu 3'), applied[1])
    wait_until(lambda: 'learning FROZEN (from the stored trials)' in again.log_text(), 10.0,
               what='the resumed learner to report the frozen state')
    (msg,) = probe.msgs[topics.FEEDFORWARD]
    assert msg.learning_state == FROZEN
