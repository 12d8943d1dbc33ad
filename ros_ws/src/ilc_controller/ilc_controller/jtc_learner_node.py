"""jtc_learner: ILC through a JointTrajectoryController, learning from /joint_states.

Thin adapter over :mod:`ilc_controller.jtc_trial` (trajectory with the learned
effort, the PD-type law), :mod:`ilc_controller.resample` (time-stamped samples
onto the reference grid) and :class:`ilc_controller.trial_store.TrialStore`.

Works the same against ``jtc_sim`` (slider_sim) and a real ros2_control JTC with
an ``effort`` command interface.

Topics (relative names):
- sub ``reference`` (latched JointTrajectory, trajectory_server): r, ṙ, r̈, dt.
- sub ``joint_states`` (sensor_msgs/JointState): recorded during each trial; every
  message must name the reference's joints (any order: mapped by name).
- pub ``<controller_name>/joint_trajectory`` (JointTrajectory): trial k, joint_names
  = the reference's, points n = 0..N-1 at n·dt with per joint the reference's
  positions, velocities, accelerations and the learned feed-forward in ``effort``
  [N] (shifted by the JTC's one-sample look-ahead), plus the release point;
  ``header.stamp`` = the trial's start (now + ``start_delay_s``), so the learner
  knows which samples belong to it.
- pub ``ilc/jtc_learner_status`` (latched ilc_interfaces/JtcLearnerStatus): state,
  the last event and its trial, the next trial, refusals and their reason, and max|e|
  (overall and per joint) and the joint_states spacing report of the last trial
  learned from; the per-trial figures also go to the log.

Joints: ``joint_names`` (default ``['slider']``); the reference's joint_names must
equal it (else the reference is refused, naming both lists, in the log and the
status' ``reason``). One law per
joint; the law's gains and the JTC's ``jtc_p`` / ``jtc_d`` may be set per joint
(``<joint>.kp`` etc., :mod:`ilc_motion_common.params`). The parameters are declared
in :mod:`ilc_controller.jtc_learner_params`; learning is
:class:`ilc_controller.learner.Learner`'s (any law but model_free; a model-based one
needs ``model_file``), through :class:`ilc_controller.jtc_trial.JTCLearning`.

The joint_states reader queue holds 20 s at 1 kHz, so a starved learner falls
behind without losing samples, and the callback is cheap: the subscription is raw,
the stamp is read from the CDR bytes and only messages inside the trial's window
are kept (as bytes); they are deserialized once the window is complete. Per trial:
record /joint_states stamped in [start − 10·dt, start + T + margin_s],
resample onto start + n·dt, learn Δu_{k+1} and store trial k (the Learner), send
trial k+1 once trial k's release point is reached (a JTC replaces its trajectory on
receipt: sent earlier, k+1 would cut the release short), to start ``settle_s``
after the release point at the earliest. Trial 0 has
Δu = 0 (PD alone); ``iterations`` ILC trials follow it. Bad samples (joint names
that do not match, a gap or missing tail longer than ``max_gap_s``, stamps that go
back) refuse the trial: logged, nothing learned or stored, the same trial is sent
again (at most ``max_refusals`` times in a row, then state FAILED; node alive).
"""
from __future__ import annotations

import math
import struct
import sys

import numpy as np
from rclpy.serialization import deserialize_message
from builtin_interfaces.msg import Duration, Time
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ilc_interfaces.msg import JtcLearnerStatus

from ilc_controller.jtc_learner_params import PARAMETERS
from ilc_controller.jtc_trial import JTCLearning, TrialCommand, trial_command, trial_signals
from ilc_controller.learner import learner_config
from ilc_controller.resample import (ResampleError, ResampleReport,
                                     ResampleSettings, joint_columns, resample_joint_states)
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

#: builtin_interfaces/Time (sec int32, nanosec uint32) right after the 4-byte CDR
#: encapsulation header: the first field of a JointState.
_STAMP = struct.Struct('<iI')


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
        self._jtc_p = [v['jtc_p'] for v in per_joint]
        self._jtc_d = [v['jtc_d'] for v in per_joint]
        try:
            self._config = learner_config({**p, 'resume': False})
            self._resample = ResampleSettings(p['max_gap_s'], p['resample_method'],
                                              p['stamp_grid'])
            self._store = TrialStore(p['storage_dir']) if p['storage_dir'] else None
            key = load_key(p[KEY_PARAM_SPEC.name])
        except (ValueError, OSError) as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._settings = self._config.settings
        self._guard = input_guard(key, p[REAL_DRIVER_SPEC.name], jtc_topics.DRIVER_INPUTS)
        self._check_state = (SampleTagVerifier(key, STATE).ok
                             if key and self._guard.tagged(jtc_topics.JOINT_STATES) else None)
        self._refused = {t: RefusalLog(self, t, who) for t, who in (
            (topics.REFERENCE, 'trajectory_server'), (jtc_topics.JOINT_STATES, ''))}
        self._refused_states = 0    # untagged joint_states of the running trial
        self._ref = None
        self._learning: JTCLearning | None = None
        self._names: tuple[str, ...] = ()   # the reference's joints, once it came
        self._k = 0
        self._delta_u = np.empty((0, 0))   # (n_joints, N) [N]
        self._r = self._rd = self._rdd = np.empty((0, 0))
        self._state = JtcLearnerStatus.WAITING
        self._event = JtcLearnerStatus.EVENT_STARTED
        self._event_trial = 0
        self._reason = ''
        self._last_trial = -1       # last trial learned from (-1 = none yet)
        self._last_peak = float('nan')   # its max|e| [m]
        self._last_peaks: list[float] = []   # per joint [m]
        self._last_report = ResampleReport()
        self._refusals = 0
        self._start_ns = 0          # start of the running trial [ns, node clock]
        self._record_from_ns = 0
        self._record_to_ns = 0
        self._next_start_ns = 0     # earliest start of the next trial
        self._send_after_ns = 0     # the running trial's release point: send no earlier
        self._recording = False
        self._send_pending = False  # a trial waits (release point, subscriber)
        self._warned_no_subscriber = False
        self._latest_ns = 0         # latest joint_states stamp seen [ns]
        self._samples: list[tuple[int, bytes]] = []
        self._traj_pub = self.create_publisher(
            JointTrajectory, jtc_topics.trajectory_topic(p['controller_name']),
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE))
        self._status_pub = self.create_publisher(JtcLearnerStatus,
                                                  jtc_topics.JTC_LEARNER_STATUS, qos.LATCHED)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED_READER)
        self.create_subscription(JointState, jtc_topics.JOINT_STATES, self._on_joint_state,
                                 QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                                            reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.VOLATILE),
                                 raw=True)
        self._timer = self.create_timer(0.02, self._on_timer)
        self._publish_status()
        self.get_logger().info(
            f"ready: joints {list(self._joints)}, {p['iterations']} iterations via "
            f"{self.resolve_topic_name(jtc_topics.trajectory_topic(p['controller_name']))}, "
            f"{self._settings[0] if len(self._settings) == 1 else self._settings}, "
            f"resampling {self._resample}")
        self.get_logger().info(self._guard.describe(
            [self.resolve_topic_name(t) for t in self._refused]))

    def _log(self, level: str, text: str) -> None:
        """The Learner's log (``log_levels.log_at``)."""
        log_at(self.get_logger(), level, text)

    # ------------------------------------------------------------ inputs
    def _on_reference(self, msg: JointTrajectory) -> None:
        key = self._guard.key if self._guard.tagged(topics.REFERENCE) else None
        try:   # joint_names other than this node's are refused, naming both lists
            ref = reference_from_msg(msg, key, joint_names=self._joints)
        except ReferenceAuthError as exc:
            self._refused[topics.REFERENCE].refuse(str(exc))
            return
        except ReferenceMessageError as exc:
            self._reason = f'reference rejected: {exc}'
            self.get_logger().error(self._reason)
            self._publish_status()
            return
        names = tuple(ref.joint_names)
        if self._ref is not None:
            if ref.n != self._ref.n or ref.dt != self._ref.dt:
                self.get_logger().error('reference changed while learning: ignored')
            return
        try:
            self._learning = JTCLearning(self._config, ref.dt, self._jtc_p, self._jtc_d,
                                         self._store, self._log)
        except ValueError as exc:
            self._reason = f'cannot learn with this reference: {exc}'
            self.get_logger().error(self._reason)
            self._state, self._event_trial = JtcLearnerStatus.FAILED, 0
            self._event = JtcLearnerStatus.EVENT_BAD_SETTINGS
            self._publish_status()
            return
        self._ref = ref
        self._names = names
        self._r, self._rd, self._rdd = ref.position, ref.velocity, ref.acceleration  # (n, N)
        self._delta_u = np.zeros((len(names), ref.n))
        self._state = JtcLearnerStatus.RUNNING
        self._next_start_ns = self.get_clock().now().nanoseconds
        self._send_trial()

    def _on_joint_state(self, data: bytes) -> None:
        if not self._recording:
            return
        if len(data) < 12:
            return
        sec, nsec = _STAMP.unpack_from(data, 4)
        t = sec * 1_000_000_000 + nsec
        self._latest_ns = max(self._latest_ns, t)
        if self._record_from_ns <= t <= self._record_to_ns:
            if self._check_state is not None and not self._check_state(data):
                self._refused_states += 1
                self._refused[jtc_topics.JOINT_STATES].refuse('no graph key tag')
                return
            self._samples.append((t, bytes(data)))

    def _decode_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stamps [ns], positions and velocities (M, J) in the reference's joint order
        of the recorded messages, in arrival order (ResampleError naming the message
        whose joint names are not the reference's, or whose values are missing).
        """
        msgs = [deserialize_message(data, JointState) for _, data in self._samples]
        pos, vel = joint_columns([m.name for m in msgs], [m.position for m in msgs],
                                 [m.velocity for m in msgs], self._names)
        return np.array([t for t, _ in self._samples], dtype=np.int64), pos, vel

    # ------------------------------------------------------------ trials
    def _send_trial(self) -> None:
        if self.get_clock().now().nanoseconds < self._send_after_ns:
            # A JTC replaces its trajectory when a new one arrives (a future start
            # included): sent earlier, trial k+1 would cut trial k's release point short
            # and leave the machine wherever that left it.
            self._send_pending = True
            return
        if self._traj_pub.get_subscription_count() == 0:
            # Nobody (no JTC) listens yet: a volatile message would be lost.
            if not self._warned_no_subscriber:
                self.get_logger().warn(f'trial {self._k}: waiting for a subscriber on '
                                       f'{self._traj_pub.topic_name} (is the controller '
                                       'active?)')
                self._warned_no_subscriber = True
            self._send_pending = True
            return
        self._send_pending = self._warned_no_subscriber = False
        ref, dt = self._ref, self._ref.dt
        cmd = trial_command(self._names, dt, self._r, self._rd, self._rdd, self._delta_u,
                            release_s=self._p['release_s'])
        msg = trajectory_msg(cmd)
        tfs_ns = np.round(cmd.time_s * 1e9).astype(np.int64).tolist()
        # Stamped once built (building 10^4 points takes a while in Python).
        now = self.get_clock().now().nanoseconds
        start = max(now + int(self._p['start_delay_s'] * 1e9), self._next_start_ns)
        msg.header.stamp = Time(sec=start // 1_000_000_000, nanosec=start % 1_000_000_000)
        dt_ns = ref.dt_ns
        self._start_ns = start
        self._record_from_ns = start - 10 * dt_ns
        self._record_to_ns = start + (ref.n - 1) * dt_ns + int(self._p['margin_s'] * 1e9)
        self._send_after_ns = start + tfs_ns[-1]
        self._next_start_ns = self._send_after_ns + int(self._p['settle_s'] * 1e9)
        self._samples = []
        self._refused_states = 0
        self._latest_ns = 0
        self._recording = True
        self._traj_pub.publish(msg)
        self._event, self._event_trial, self._reason = JtcLearnerStatus.EVENT_SENT, self._k, ''
        self._publish_status()
        peaks = ', '.join(f'{j} {float(np.max(np.abs(du))):.3f} N'
                          for j, du in zip(self._names, self._delta_u))
        self.get_logger().info(f'trial {self._k} sent: starts at {start / 1e9:.3f} s, '
                               f'max |effort| {peaks}')

    def _on_timer(self) -> None:
        if self._state == JtcLearnerStatus.RUNNING and self._send_pending:
            self._send_trial()
        if self._state != JtcLearnerStatus.RUNNING or not self._recording:
            return
        now = self.get_clock().now().nanoseconds
        complete = self._latest_ns >= self._record_to_ns
        late = now > self._record_to_ns + int(self._p['wait_s'] * 1e9)
        if not (complete or late):
            return
        self._recording = False
        self._finish_trial()

    def _finish_trial(self) -> None:
        k, ref = self._k, self._ref
        try:
            if len(self._samples) < 2:
                raise ResampleError(f'{len(self._samples)} joint_states samples in the '
                                    'trial window (is the controller running?)'
                                    + self._refused_text())
            stamps, pos, vel = self._decode_samples()
            # Relative to the start (ns -> s keeps the sub-microsecond digits).
            grid = np.arange(ref.n) * ref.dt
            res = resample_joint_states((stamps - self._start_ns) * 1e-9, self._names, pos,
                                        vel, grid, self._names, self._resample)
        except (ResampleError, ValueError) as exc:
            self._refuse(k, str(exc))
            return
        signals = trial_signals(self._r, self._rd, res, self._delta_u, ref.dt)
        try:
            next_du, metrics, per_joint = self._learning.update(self._delta_u, signals,
                                                                res.filled)
        except ValueError as exc:
            self._refuse(k, str(exc))
            return
        self._refusals = 0
        self._last_trial, self._last_peak = k, metrics.max_abs_error_m
        self._last_peaks = [m.max_abs_error_m for m in per_joint]
        self._last_report = res.report
        joints = (' (' + ', '.join(f'{j} {m.max_abs_error_m:.3e}'
                                   for j, m in zip(self._names, per_joint)) + ')'
                  if len(per_joint) > 1 else '')
        self.get_logger().info(
            f'trial {k}: max|e| {metrics.max_abs_error_m:.3e} m{joints}, rms '
            f'{metrics.rms_error_m:.3e} m; joint_states: {res.report.describe()}')
        self._event, self._event_trial, self._reason = JtcLearnerStatus.EVENT_LEARNED, k, ''
        if k >= self._p['iterations']:
            self._state = JtcLearnerStatus.DONE
            self._publish_status()
            return
        self._k, self._delta_u = k + 1, next_du
        self._publish_status()
        self._send_trial()

    def _refused_text(self) -> str:
        if not self._refused_states:
            return ''
        return (f'; {self._refused_states} refused as not tagged with the graph key '
                f'({REAL_DRIVER_SPEC.name} is false: see docs/REAL_DRIVER.md)')

    def _refuse(self, k: int, reason: str) -> None:
        self._refusals += 1
        self.get_logger().error(f'trial {k} refused, nothing learned: {reason}')
        self._event, self._event_trial, self._reason = JtcLearnerStatus.EVENT_REFUSED, k, reason
        if self._refusals >= self._p['max_refusals']:
            self._state = JtcLearnerStatus.FAILED
            self.get_logger().error(f'{self._refusals} trials refused in a row: giving up')
            self._publish_status()
            return
        self._publish_status()
        self._send_trial()

    def _publish_status(self) -> None:
        """Latch the state, the last event and the last trial learned from."""
        rep = self._last_report
        msg = JtcLearnerStatus(
            state=self._state, event=self._event, event_trial=self._event_trial,
            next_trial=self._k, iterations=self._p['iterations'], refusals=self._refusals,
            reason=self._reason, joint_names=list(self._names or self._joints),
            last_trial=self._last_trial,
            last_max_abs_error_m=float(self._last_peak),
            # NaN per joint = none yet: never an empty float64[] (rosbags 0.11.9
            # cannot decode an empty float64 sequence as Fast-CDR writes it)
            last_max_abs_error_per_joint_m=[float(x) for x in self._last_peaks]
            or [math.nan] * len(self._names or self._joints),
            samples=rep.samples,
            duplicates=rep.duplicates, late_spacings=rep.late_spacings,
            spacing_mean_s=rep.period_mean_s, spacing_std_s=rep.period_std_s,
            spacing_p99_s=rep.period_p99_s, spacing_max_s=rep.period_max_s,
            missing_head_s=rep.missing_head_s, missing_tail_s=rep.missing_tail_s)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    """Run jtc_learner; exit code 1 on a bad configuration."""
    # The events executor: ~1.5x cheaper per callback, joint_states come at 1 kHz.
    return run_node(JTCLearnerNode, 'jtc_learner', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
