"""pd_controller and ilc_learner with two joints, each alone on live topics; the
probe plays the plant, the reference and the controller.

The controller's commands carry both motors and equal, state by state, what the
numpy TrialController (the same per-joint PD laws) answers to the same states; a
state that names other joints is refused, counted bad, and the node goes on. The
learner's Δu_1 is one pd_type update per joint with that joint's gains. Messages for
other joints are refused clearly. Every wait is on an event with a deadline, never a
fixed sleep.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration  # noqa: E402
from ilc_interfaces.msg import Feedforward, LearnerStatus, TrialData, TrialStart  # noqa: E402
from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion_common.graph_auth import sample_trial  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_nodes import (DT, DT_NS, LEARNER, PD, STARTUP_S, TRAJ, Probe,  # noqa: E402
                        exits_with_error, spec, wait_matched)
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion_common.array_codec import read_trial_data  # noqa: E402
from ilc_motion_common.messages import feedforward_message, trial_data_message  # noqa: E402
from ilc_motion_common.reference_msg import ReferenceArrays  # noqa: E402

JOINTS = ('gantry_x', 'gantry_y')
GAINS = ((207.8, 4.10), (150.0, 2.5))    # gantry_x the defaults, gantry_y its own

#: The reference decoder for several joints (ReferenceArrays.joint_names, 2-D arrays)
#: is helper A's part of issue 9 (branch joints_plant); this test needs it.
needs_joint_reference = pytest.mark.skipif(
    'joint_names' not in getattr(ReferenceArrays, '__dataclass_fields__', {}),
    reason='reference_msg decodes one joint only on this branch (the n-joint decoder '
           'comes with joints_plant)')


def reference(n: int) -> SimpleNamespace:
    """Two smooth, different motions from rest [m, m/s, m/s²], (2, n) each."""
    t = np.arange(n) * DT
    w = 2 * np.pi * np.array([[2.0], [3.0]])
    amp = np.array([[0.01], [0.004]])
    return SimpleNamespace(dt=DT, joint_names=JOINTS,
                           position=amp * (1 - np.cos(w * t)),
                           velocity=amp * w * np.sin(w * t),
                           acceleration=amp * w * w * np.cos(w * t))


def reference_msg(ref: SimpleNamespace) -> JointTrajectory:
    """The contract's reference message for n joints, built by hand (no key)."""
    points = []
    for i in range(ref.position.shape[1]):
        sec, nsec = divmod(i * DT_NS, 1_000_000_000)
        points.append(JointTrajectoryPoint(
            positions=ref.position[:, i].tolist(), velocities=ref.velocity[:, i].tolist(),
            accelerations=ref.acceleration[:, i].tolist(),
            time_from_start=Duration(sec=sec, nanosec=nsec)))
    return JointTrajectory(joint_names=list(JOINTS), points=points)


def state(n: int, y, v, names=JOINTS) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * DT_NS, 1_000_000_000)
    msg.name = list(names)
    msg.position = [float(x) for x in y]
    msg.velocity = [float(x) for x in v]
    msg.effort = [0.0] * len(names)
    return msg


def drive_trial(probe, states, pd, expected_tc, ref, rng, k: int, commands):
    """Play the plant through trial k (state 0 resent until answered; in trial 0 state 50
    also with the joints swapped, which must be refused); returns the commands' efforts
    and the numpy TrialController's, one row per sample.
    """
    n = ref.position.shape[1]
    got, expected = [], []
    for i in range(n):
        y = ref.position[:, i] + 1e-4 * rng.standard_normal(2)
        v = ref.velocity[:, i] + 1e-3 * rng.standard_normal(2)
        if i == 0:   # resend state 0 until the controller has armed (as slider_sim does)
            def answered(y=y, v=v, k=k):
                if not commands(k, 0):
                    states.publish(state(0, y, v))
                return commands(k, 0)
            cmd = probe.wait_for(answered, 10.0, f'command 0 of trial {k}')[0]
        else:
            if i == 50 and k == 0:  # the joints in the other order: refused, counted bad
                states.publish(state(i, y[::-1], v[::-1], names=JOINTS[::-1]))
                wait_until(lambda: "slider/state names joints ['gantry_y', 'gantry_x']"
                           in pd.log_text(), 10.0,
                           what='the wrong joint names to be refused')
                assert not commands(k, i) and pd.is_running()
            states.publish(state(i, y, v))
            cmd = probe.wait_for(lambda i=i, k=k: commands(k, i) and commands(k, i)[0],
                                 10.0, f'command {i} of trial {k}')
        assert list(cmd.name) == ['gantry_x_motor', 'gantry_y_motor']
        got.append(list(cmd.effort))
        expected.append(expected_tc.receive(i * DT_NS, y, v).tolist())
    return got, expected


@needs_joint_reference
def test_two_joint_controller_answers_both_motors_as_the_numpy_controller(
        launch_node, ros_node) -> None:
    """Trial 0 (PD + Δu_0, a state with the joints swapped injected) and trial 1
    (LFFC): every command, the trial data, /diagnostics and lffc/parameters against
    the numpy TrialController with the same per-joint PD gains and LFFCs.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from ilc_controller.lffc import MRASFeedforward
    from ilc_controller.pd import PDController
    from ilc_controller.trial_controller import TrialController
    from ilc_controller.trial_record import Phase
    from ilc_interfaces.msg import LffcParameters
    from ilc_motion_common.array_codec import lffc_parameter_values
    n = 200
    probe = Probe(ros_node)
    probe.listen(topics.SLIDER_COMMAND, JointState, qos.STREAM)
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    probe.listen(topics.DIAGNOSTICS, DiagnosticArray, 10)
    probe.listen(topics.LFFC_PARAMETERS, LffcParameters, qos.LFFC_PARAMETERS)
    ref = reference(n)
    ref_pub = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
    ff_pub = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    states = probe.node.create_publisher(JointState, topics.SLIDER_STATE, qos.STREAM)
    delta_u = np.vstack([0.05 * np.sin(np.arange(n) * 0.03), -0.02 * np.ones(n)])
    ref_pub.publish(reference_msg(ref))
    ff_pub.publish(feedforward_message(0, delta_u, joint_names=JOINTS))
    pd = launch_node(spec(PD, joint_names=list(JOINTS),
                          gantry_y={'kp_a_per_m': GAINS[1][0], 'kd_as_per_m': GAINS[1][1]}))
    wait_matched(start, 1)
    wait_matched(states, 1)
    wait_until(lambda: f'reference: {n} samples' in pd.log_text()
               and f'feed-forward tagged 0: {n} values x 2 joints' in pd.log_text(),
               STARTUP_S, what='the controller to get the reference and Δu_0')

    def commands(k: int, i: int) -> list[JointState]:
        return [m for m in probe.msgs[topics.SLIDER_COMMAND] if sample_trial(m.header.frame_id) == k
                and m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == i * DT_NS]

    def trial_data(k: int):
        for msg in probe.msgs[topics.TRIAL_DATA]:
            if msg.trial == k:
                return read_trial_data(msg)
        return None

    lffcs = [MRASFeedforward(), MRASFeedforward()]   # the node's default LFFC settings
    expected_tc = TrialController([PDController(*g) for g in GAINS], lffcs,
                                  joint_names=JOINTS)
    rng = np.random.default_rng(3)
    for k, phase in ((0, Phase.PD), (1, Phase.LFFC)):
        du = delta_u if k == 0 else np.zeros((2, n))
        if k == 1:
            ff_pub.publish(feedforward_message(1, du, joint_names=JOINTS))
            wait_until(lambda: 'feed-forward tagged 1' in pd.log_text(), 10.0,
                       what='the controller to get Δu_1')
        expected_tc.arm(k, ref, du, phase)
        start.publish(trial_start_msg(k, k, phase=int(phase)))
        got, expected = drive_trial(probe, states, pd, expected_tc, ref, rng, k, commands)
        np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12,
                                   err_msg=f'trial {k}')
        data = probe.wait_for(lambda k=k: trial_data(k), 10.0, f'trial data {k}')
        assert data.joint_names == JOINTS and data.health.valid
        assert data.health.bad == (1 if k == 0 else 0)
        record = expected_tc.record()
        for name in record.signals:
            if name != 't':
                assert data.signals[name].shape == (2, n)
            np.testing.assert_allclose(data.signals[name], record.signals[name], rtol=0.0,
                                       atol=1e-12, err_msg=f'trial {k} {name}')
    # /diagnostics of trial 0: every joint's max|e| and the overall one
    diag = probe.wait_for(lambda: probe.msgs[topics.DIAGNOSTICS], 10.0, '/diagnostics')[0]
    (status,) = diag.status
    values = {kv.key: kv.value for kv in status.values}
    peaks = np.max(np.abs(trial_data(0).signals['e']), axis=1)
    assert status.hardware_id == 'gantry_x,gantry_y'
    assert [float(values[f'max_abs_error_m.{j}']) for j in JOINTS] == pytest.approx(peaks,
                                                                               rel=1e-6)
    assert float(values['max_abs_error_m']) == pytest.approx(peaks.max(), rel=1e-6)
    # lffc/parameters after the LFFC trial: one row per joint, the numpy LFFCs' values
    last = probe.wait_for(lambda: [m for m in probe.msgs[topics.LFFC_PARAMETERS]
                                   if m.trial == 1 and m.sample == n], 10.0,
                          'lffc/parameters at the end of trial 1')[-1]
    assert list(last.joint_names) == list(JOINTS)
    np.testing.assert_allclose(lffc_parameter_values(last), [lf.parameters for lf in lffcs],
                               rtol=0.0, atol=1e-12)
    assert pd.is_running()


def test_two_joint_controller_refuses_a_one_joint_reference(launch_node, ros_node) -> None:
    """The default one-joint reference ('slider') does not name the controller's joints:
    refused with both lists, nothing armed, the node alive.
    """
    from ilc_motion_common.reference_msg import reference_to_msg
    probe = Probe(ros_node)
    ref_pub = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
    r = np.linspace(0.0, 0.01, 50)
    ref_pub.publish(reference_to_msg(DT, r, np.zeros(50), np.zeros(50)))
    pd = launch_node(spec(PD, joint_names=list(JOINTS)))
    wait_until(lambda: 'reference rejected' in pd.log_text(), STARTUP_S,
               what='the one-joint reference to be refused')
    text = pd.log_text()
    assert "['slider']" in text and "['gantry_x', 'gantry_y']" in text, text[-2000:]
    assert pd.is_running()


def two_joint_trial(n: int, seed: int = 1) -> dict:
    """Trial signals of two joints: t (N,), the others (2, N)."""
    rng = np.random.default_rng(seed)
    ref = reference(n)
    y = ref.position - 1e-4 * rng.standard_normal((2, n))
    u_fb = 0.1 * rng.standard_normal((2, n))
    return {'t': np.arange(n) * DT, 'r': ref.position, 'y': y, 'v': ref.velocity,
            'e': ref.position - y, 'u_fb': u_fb, 'u_ff': np.zeros((2, n)), 'u': u_fb}


@needs_joint_reference
def test_two_joint_learner_updates_each_joint_with_its_own_gains(launch_node,
                                                                 ros_node) -> None:
    from ilc_controller.ilc import ILCSettings, pd_type_update
    n = 300
    probe = Probe(ros_node)
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    probe.listen(topics.LEARNER_STATUS, LearnerStatus, qos.LATCHED)
    ref_pub = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    ref_pub.publish(reference_msg(reference(n)))
    learner = launch_node(spec(LEARNER, joint_names=list(JOINTS),
                               gantry_y={'kp': 0.8, 'kd_s': 0.02, 'lead_samples': 2}))
    du0 = probe.wait_for(lambda: probe.feedforward(0, joint=None), STARTUP_S, 'Δu tagged 0')
    np.testing.assert_array_equal(du0, np.zeros((2, n)))
    trial = two_joint_trial(n)
    wait_matched(data_pub, 1)
    data_pub.publish(trial_data_message(0, trial, joint_names=JOINTS))
    du1 = probe.wait_for(lambda: probe.feedforward(1, joint=None), 10.0, 'Δu tagged 1')
    settings = (ILCSettings(), ILCSettings(kp=0.8, kd_s=0.02, lead_samples=2))
    for j, s in enumerate(settings):
        np.testing.assert_allclose(du1[j], pd_type_update(np.zeros(n), trial['u_fb'][j], DT, s),
                                   rtol=0, atol=1e-12)
    status = probe.wait_for(lambda: [m for m in probe.msgs[topics.LEARNER_STATUS]
                                     if m.next_trial == 1], 10.0, 'the status of trial 0')[-1]
    peaks = np.max(np.abs(trial['e']), axis=1)
    assert list(status.joint_names) == list(JOINTS)
    np.testing.assert_allclose(status.last_max_abs_error_per_joint_m, peaks, rtol=1e-15)
    assert status.last_max_abs_error_m == pytest.approx(float(peaks.max()), rel=1e-15)
    # trial data of the joints in another order: refused, nothing learned
    swapped = {name: v if name == 't' else v[::-1] for name, v in two_joint_trial(n).items()}
    data_pub.publish(trial_data_message(1, swapped, joint_names=JOINTS[::-1]))
    wait_until(lambda: "trial data 1 rejected: its joint_names ['gantry_y', 'gantry_x'] are "
               "not the learner's joint_names ['gantry_x', 'gantry_y']" in learner.log_text(),
               10.0, what='the swapped trial data to be refused')
    assert probe.feedforward(2) is None and learner.is_running()


def test_one_joint_learner_refuses_trial_data_of_other_joints(launch_node, ros_node) -> None:
    n = 300
    probe = Probe(ros_node)
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    launch_node(spec(TRAJ, duration_s=n * DT))
    learner = launch_node(spec(LEARNER))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    wait_matched(data_pub, 1)
    data_pub.publish(trial_data_message(0, two_joint_trial(n), joint_names=JOINTS))
    wait_until(lambda: "trial data 0 rejected: its joint_names ['gantry_x', 'gantry_y'] are "
               "not the learner's joint_names ['slider']" in learner.log_text(), 10.0,
               what='the two-joint trial data to be refused')
    assert probe.feedforward(1) is None and learner.is_running()


@pytest.mark.parametrize('law', ['norm_optimal', 'mimo_norm_optimal', 'constrained'])
def test_a_model_based_law_for_two_joints_without_a_model_file_exits_with_code_1(
        launch_node, law) -> None:
    exits_with_error(launch_node(spec(LEARNER, law=law, joint_names=list(JOINTS))),
                     f"law {law} for several joints (joint_names ['gantry_x', 'gantry_y']) "
                     'needs their coupled model file')
