"""jtc_learner: ILC through a JointTrajectoryController, learning from /joint_states.

A thin adapter: the trial sequence is :mod:`ilc_controller.jtc_session`'s (windows,
recording, learning, refusals), the trajectory and the law :mod:`ilc_controller.jtc_trial`'s
(:class:`ilc_controller.learner.Learner`, any law but model_free, one per joint), the
parameters :mod:`ilc_controller.jtc_learner_params`'. Works the same against ``jtc_sim``
and a real ros2_control JTC with an ``effort`` command interface (docs/REAL_DRIVER.md).

Topics (relative names; docs/ARCHITECTURE.md, JTC mode):
- sub ``reference`` (latched JointTrajectory): r, ṙ, r̈, dt; its joint_names must be
  ``joint_names`` (else refused, naming both lists, in the log and the status' reason).
- sub ``joint_states`` (sensor_msgs/JointState, raw, 20 s at 1 kHz of queue): only
  messages stamped in the trial's window are kept, as bytes; each must name the
  reference's joints (any order: mapped by name).
- pub ``<controller_name>/joint_trajectory``: trial k, per point the reference and the
  learned effort [N], plus the release point; ``header.stamp`` = the trial's start.
- pub ``ilc/jtc_learner_status`` (latched ilc_interfaces/JtcLearnerStatus): state, last
  event, refusals and their reason, the last trial's max|e| and spacing report.

A refused trial (bad samples: joint names, a gap over ``max_gap_s``, stamps that go
back) is logged and sent again, at most ``max_refusals`` times in a row (then FAILED,
node alive). With ``graph_key_file`` the reference and joint_states must carry the graph
key's tag; ``real_driver`` true takes a real driver's untagged joint_states
(:mod:`ilc_motion_common.driver_inputs`).
"""
from __future__ import annotations

import sys

import numpy as np
from rclpy.serialization import deserialize_message
from builtin_interfaces.msg import Duration, Time
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ilc_interfaces.msg import JtcLearnerStatus

from ilc_controller.jtc_learner_params import PARAMETERS
from ilc_controller.jtc_session import (Progress, StateRecorder, TrialWindow, learn_trial,
                                        trial_window)
from ilc_controller.jtc_trial import JTCLearning, TrialCommand, trial_command
from ilc_controller.learner_settings import learner_config
from ilc_controller.resample import ResampleSettings
from ilc_controller.trial_store import TrialStore
from ilc_motion_common.log_levels import log_at
from ilc_motion_common import jtc_topics, qos, topics
from ilc_motion_common.driver_inputs import REAL_DRIVER_SPEC, input_guard
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import STATE, SampleTagVerifier, load_key
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC, RefusalLog
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, declare_parameters,
                                      joint_values)
from ilc_motion_common.reference_msg import (ReferenceAuthError, ReferenceMessageError,
                                             reference_from_msg)


def trajectory_msg(cmd: TrialCommand, effort: bool = True) -> JointTrajectory:
    """A trial's JointTrajectory (header.stamp 0): per point the positions,
    velocities, accelerations and (with ``effort``) the effort of every joint.
    Without ``effort`` the same points are a reference message (r, ṙ, r̈).
    """
    msg = JointTrajectory(joint_names=list(cmd.names))
    tfs_ns = np.round(cmd.time_s * 1e9).astype(np.int64).tolist()
    efforts = cmd.effort.tolist() if effort else [[]] * len(tfs_ns)
    msg.points = [JointTrajectoryPoint(
        positions=q, velocities=v, accelerations=a, effort=e,
        time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))
        for ns, q, v, a, e in zip(tfs_ns, cmd.positions.tolist(), cmd.velocities.tolist(),
                                  cmd.accelerations.tolist(), efforts)]
    return msg


class JTCLearnerNode(Node):
    """Sends trial k to the JTC, records /joint_states, learns, sends k+1."""

    def __init__(self) -> None:
        super().__init__('jtc_learner')
        p = declare_parameters(self, PARAMETERS)
        self._p = p
        self._joints = tuple(p[JOINT_NAMES_SPEC.name])
        per_joint = [joint_values(p, j) for j in self._joints]
        self._gains = ([v['jtc_p'] for v in per_joint], [v['jtc_d'] for v in per_joint])
        try:
            self._config = learner_config({**p, 'resume': False})
            self._resample = ResampleSettings(p['max_gap_s'], p['resample_method'],
                                              p['stamp_grid'])
            self._store = TrialStore(p['storage_dir']) if p['storage_dir'] else None
            key = load_key(p[KEY_PARAM_SPEC.name])
        except (ValueError, OSError) as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._guard = input_guard(key, p[REAL_DRIVER_SPEC.name], jtc_topics.DRIVER_INPUTS)
        self._refused = {t: RefusalLog(self, t, who) for t, who in (
            (topics.REFERENCE, 'trajectory_server'), (jtc_topics.JOINT_STATES, ''))}
        self._recorder = StateRecorder(SampleTagVerifier(key, STATE).ok if key and
                                       self._guard.tagged(jtc_topics.JOINT_STATES) else None)
        self._run = Progress(p['iterations'], p['max_refusals'])
        self._ref = None
        self._learning: JTCLearning | None = None
        self._names: tuple[str, ...] = ()   # the reference's joints, once it came
        self._delta_u = np.empty((0, 0))   # (n_joints, N) [N]
        self._state, self._event, self._event_trial = (JtcLearnerStatus.WAITING,
                                                       JtcLearnerStatus.EVENT_STARTED, 0)
        self._window: TrialWindow | None = None   # the running trial's (node clock)
        # a trial waits (release point, subscriber); the wait for a subscriber was logged
        self._send_pending = self._warned_no_subscriber = False
        self._traj_pub = self.create_publisher(
            JointTrajectory, jtc_topics.trajectory_topic(p['controller_name']),
            qos.JTC_TRAJECTORY)
        self._status_pub = self.create_publisher(JtcLearnerStatus,
                                                  jtc_topics.JTC_LEARNER_STATUS, qos.LATCHED)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED_READER)
        self.create_subscription(JointState, jtc_topics.JOINT_STATES, self._on_joint_state,
                                 qos.STREAM, raw=True)
        self._timer = self.create_timer(0.02, self._on_timer)
        self._publish_status()
        self.get_logger().info(
            f"ready: joints {list(self._joints)}, {p['iterations']} iterations via "
            f"{self._traj_pub.topic_name}, {self._config.settings}, resampling "
            f"{self._resample}; " + self._guard.describe(
                [self.resolve_topic_name(t) for t in self._refused]))

    def _log(self, level: str, text: str) -> None:
        """The Learner's log (``log_levels.log_at``)."""
        log_at(self.get_logger(), level, text)

    def _fail(self, event: int, reason: str) -> None:
        self.get_logger().error(reason)
        self._state, self._event_trial, self._event = JtcLearnerStatus.FAILED, 0, event
        self._run.reason = reason
        self._publish_status()

    # ------------------------------------------------------------ inputs
    def _on_reference(self, msg: JointTrajectory) -> None:
        key = self._guard.key if self._guard.tagged(topics.REFERENCE) else None
        try:   # joint_names other than this node's are refused, naming both lists
            ref = reference_from_msg(msg, key, joint_names=self._joints)
        except ReferenceAuthError as exc:
            self._refused[topics.REFERENCE].refuse(str(exc))
            return
        except ReferenceMessageError as exc:
            self._run.reason = f'reference rejected: {exc}'
            self.get_logger().error(self._run.reason)
            self._publish_status()
            return
        if self._ref is not None:
            if ref.n != self._ref.n or ref.dt != self._ref.dt:
                self.get_logger().error('reference changed while learning: ignored')
            return
        try:
            self._learning = JTCLearning(self._config, ref.dt, *self._gains, self._store,
                                         self._log)
        except ValueError as exc:
            self._fail(JtcLearnerStatus.EVENT_BAD_SETTINGS,
                       f'cannot learn with this reference: {exc}')
            return
        self._ref, self._names = ref, tuple(ref.joint_names)
        self._delta_u = np.zeros((len(self._names), ref.n))
        self._state = JtcLearnerStatus.RUNNING
        self._send_trial()

    def _on_joint_state(self, data: bytes) -> None:
        if not self._recorder.offer(data):
            self._refused[jtc_topics.JOINT_STATES].refuse('no graph key tag')

    # ------------------------------------------------------------ trials
    def _send_trial(self) -> None:
        # A JTC replaces its trajectory when a new one arrives (a future start included):
        # sent before trial k's release point, k+1 would cut it short.
        if self._window and self.get_clock().now().nanoseconds < self._window.send_after_ns:
            self._send_pending = True
            return
        if self._traj_pub.get_subscription_count() == 0:
            # Nobody (no JTC) listens yet: a volatile message would be lost.
            if not self._warned_no_subscriber:
                self.get_logger().warn(f'trial {self._run.k}: waiting for a subscriber on '
                                       f'{self._traj_pub.topic_name} (is the controller active?)')
            self._send_pending = self._warned_no_subscriber = True
            return
        self._send_pending = self._warned_no_subscriber = False
        ref, p = self._ref, self._p
        cmd = trial_command(self._names, ref.dt, ref.position, ref.velocity, ref.acceleration,
                            self._delta_u, release_s=p['release_s'])
        msg = trajectory_msg(cmd)
        # Stamped once built (building 10^4 points takes a while in Python).
        w = self._window = trial_window(
            self.get_clock().now().nanoseconds, self._window.next_start_ns if self._window
            else 0, ref.n, ref.dt_ns, int(round(cmd.time_s[-1] * 1e9)), p['start_delay_s'],
            p['margin_s'], p['settle_s'])
        msg.header.stamp = Time(sec=w.start_ns // 1_000_000_000,
                                nanosec=w.start_ns % 1_000_000_000)
        self._recorder.begin(w)
        self._traj_pub.publish(msg)
        self._event, self._event_trial = JtcLearnerStatus.EVENT_SENT, self._run.k
        self._run.reason = ''
        self._publish_status()
        peaks = ', '.join(f'{j} {float(np.max(np.abs(du))):.3f} N'
                          for j, du in zip(self._names, self._delta_u))
        self.get_logger().info(f'trial {self._run.k} sent: starts at {w.start_ns / 1e9:.3f} '
                               f's, max |effort| {peaks}')

    def _on_timer(self) -> None:
        if self._state != JtcLearnerStatus.RUNNING:
            return
        if self._send_pending:
            self._send_trial()
        if self._recorder.due(self.get_clock().now().nanoseconds, self._p['wait_s']):
            self._finish_trial()

    def _finish_trial(self) -> None:
        k, ref, run = self._run.k, self._ref, self._run
        try:
            out = learn_trial(self._learning, self._names, ref.position, ref.velocity, ref.dt,
                              self._recorder, self._window.start_ns,
                              lambda data: deserialize_message(data, JointState),
                              self._delta_u, self._resample)
        except ValueError as exc:   # ResampleError included
            self.get_logger().error(f'trial {k} refused, nothing learned: {exc}')
            self._event, self._event_trial = JtcLearnerStatus.EVENT_REFUSED, k
            if run.refused(k, str(exc)):
                self._state = JtcLearnerStatus.FAILED
                self.get_logger().error(f'{run.refusals} trials refused in a row: giving up')
        else:
            self.get_logger().info(out.describe(k, self._names))
            self._event, self._event_trial = JtcLearnerStatus.EVENT_LEARNED, k
            if run.learned(k, out):
                self._state = JtcLearnerStatus.DONE
            self._delta_u = out.next_delta_u
        self._publish_status()
        if self._state == JtcLearnerStatus.RUNNING:
            self._send_trial()   # trial k again after a refusal, else k + 1

    def _publish_status(self) -> None:
        """Latch the state, the last event and the last trial learned from."""
        msg = JtcLearnerStatus(state=self._state, event=self._event,
                               event_trial=self._event_trial,
                               **self._run.status_fields(self._names or self._joints))
        msg.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    """Run jtc_learner; exit code 1 on a bad configuration."""
    # The events executor: ~1.5x cheaper per callback, joint_states come at 1 kHz.
    return run_node(JTCLearnerNode, 'jtc_learner', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
