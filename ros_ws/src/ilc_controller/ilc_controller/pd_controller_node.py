"""pd_controller: PD feedback plus learned feed-forward, in lockstep with slider_sim.

u_n = Kp·e_n + Kd·ė_n + Δu_k[n] [A], e = r − y, ė = ṙ − v (thin adapter over
:class:`ilc_controller.pd.PDController`).

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``reference`` (latched JointTrajectory): r, ṙ and N, dt.
- sub ``ilc/feedforward`` (latched Float64MultiArray): Δu_k tagged ``trial=<k>``.
- sub ``trial/start`` (UInt32): reset the buffers for trial k.
- sub ``slider/state`` (JointState): answer state n with command n (same stamp).
- pub ``slider/command`` (JointState, effort [i] A).
- pub ``ilc/trial_data`` (latched Float64MultiArray): the whole trial k after sample N−1,
  its label ending in the lockstep counters ``valid=1;lost=0;dup=0;stale=0;bad=0``
  (:mod:`ilc_motion_common.lockstep`).

Faults are detected on the cold path only (the expected state costs one stamp
compare and one finiteness test): a state with a gap in its stamp (lost states),
a duplicate, a stale state or a bad state (non-finite, missing values, stamp off
the n·dt grid) is counted, logged, and never integrated silently; a trial with
lost samples (NaN in its data) is marked ``valid=0``. A feed-forward tagged for
another trial than the pending one is ignored with a warning (the controller waits
for the right tag).
"""
from __future__ import annotations

import math
import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, UInt32
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.pd import PDController
from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import CodecError, decode_feedforward, encode_trial
from ilc_motion_common.executors import fast_executor, spin_until_shutdown
from ilc_motion_common.lockstep import LockstepCounters
from ilc_motion_common.messages import from_multiarray, to_multiarray
from ilc_motion_common.params import (ParameterError, ParamSpec, declare_parameters,
                                      exit_on_parameter_error, init_or_exit)
from ilc_motion_common.reference_msg import (ReferenceArrays, ReferenceMessageError,
                                               reference_from_msg)

#: Parameters of pd_controller; config/pd_controller.yaml holds the same defaults.
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('kp_a_per_m', 207.8, 'proportional gain Kp [A/m]', 0.0, 1e9),
    ParamSpec('kd_as_per_m', 4.10, 'derivative gain Kd [A·s/m]', 0.0, 1e9),
)

_NS_PER_S = 1_000_000_000


class PDControllerNode(Node):
    """Answers every plant state of a trial with a command and records the trial."""

    def __init__(self) -> None:
        super().__init__('pd_controller')
        p = declare_parameters(self, PARAMETERS)
        self._pd = PDController(p['kp_a_per_m'], p['kd_as_per_m'])
        self._ref: ReferenceArrays | None = None  # latest reference
        # The active trial's reference (python lists: cheapest per-sample indexing).
        self._n_samples = 0
        self._dt = 0.0
        self._dt_ns = 0
        self._r = np.empty(0)
        self._r_list: list[float] = []
        self._rd_list: list[float] = []
        # Feed-forward Δu_k: tag and values (None until one arrives).
        self._ff_k: int | None = None
        self._ff = np.empty(0)
        self._trial_ff = np.empty(0)
        self._ff_list: list[float] = []
        # Trial state.
        self._pending_trial: int | None = None   # trial/start seen, not yet armed
        self._trial = -1
        self._active = False
        self._next = 0                            # next sample to answer
        self._y = self._v = self._u_fb = self._u = np.empty(0)
        self.ignored_states = 0
        self.counters = LockstepCounters()        # this trial's unexpected states
        self._faults_logged: set[str] = set()

        self._cmd = JointState()
        self._cmd.name = [topics.MOTOR_JOINT]
        self._cmd_pub = self.create_publisher(JointState, topics.SLIDER_COMMAND, qos.STREAM)
        self._data_pub = self.create_publisher(Float64MultiArray, topics.TRIAL_DATA,
                                               qos.LATCHED)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED)
        self.create_subscription(Float64MultiArray, topics.FEEDFORWARD, self._on_feedforward,
                                 qos.LATCHED)
        self.create_subscription(UInt32, topics.TRIAL_START, self._on_trial_start, qos.STREAM)
        self.create_subscription(JointState, topics.SLIDER_STATE, self._on_state, qos.STREAM)
        self.get_logger().info(f"ready: Kp {p['kp_a_per_m']} A/m, Kd {p['kd_as_per_m']} A·s/m")

    # ------------------------------------------------------ once per trial
    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            ref = reference_from_msg(msg)
        except ReferenceMessageError as exc:
            self.get_logger().error(f'reference rejected: {exc}')
            return
        self._ref = ref
        n = ref.n
        if self._ff_k is not None and self._ff.size != n:
            self.get_logger().error(f'feed-forward tagged {self._ff_k} has {self._ff.size} '
                                    f'values but the new reference has {n}: dropped')
            self._ff_k = None
        self.get_logger().info(f'reference: {n} samples, dt {ref.dt} s')
        self._try_arm()

    def _on_feedforward(self, msg: Float64MultiArray) -> None:
        try:
            k, values = decode_feedforward(*from_multiarray(msg))
        except CodecError as exc:
            self.get_logger().error(f'feed-forward rejected (malformed: {exc}); '
                                    f'keeping the one tagged {self._ff_k}')
            return
        if self._ref is not None and values.size != self._ref.n:
            self.get_logger().error(
                f'feed-forward tagged {k} rejected: {values.size} values, the reference has '
                f'{self._ref.n}; keeping the one tagged {self._ff_k}')
            return
        if not np.all(np.isfinite(values)):
            self.get_logger().error(f'feed-forward tagged {k} rejected: non-finite values; '
                                    f'keeping the one tagged {self._ff_k}')
            return
        self._ff_k = k
        self._ff = values.copy()
        self.get_logger().info(f'feed-forward tagged {k}: {values.size} values, max |Δu| '
                               f'{float(np.max(np.abs(values), initial=0.0)):.3e} A')
        pending = self._pending_trial
        if pending is not None and k != pending:
            self.get_logger().warn(f'feed-forward tagged {k} ignored for trial {pending}: '
                                   f'still waiting for the feed-forward tagged {pending}')
        self._try_arm()

    def _on_trial_start(self, msg: UInt32) -> None:
        k = int(msg.data)
        if self._active:
            self.get_logger().warn(f'trial {k} starts while trial {self._trial} was at sample '
                                   f'{self._next}: abandoned')
            self._active = False
        self._pending_trial = k
        self._try_arm()

    def _try_arm(self) -> None:
        """Start the pending trial once the reference and Δu tagged k are here."""
        k = self._pending_trial
        if k is None or self._active:
            return
        ref = self._ref
        if ref is None:
            self.get_logger().info(f'trial {k}: waiting for the reference')
            return
        if self._ff_k != k:
            # info, not warn: the learner's Δu may simply not be here yet (the
            # orchestrator saw it first); a wrong tag arriving is warned in
            # _on_feedforward.
            self.get_logger().info(f'trial {k}: waiting for the feed-forward tagged {k} '
                                   f'(have {self._ff_k}); states are ignored until it '
                                   'arrives')
            return
        self._pending_trial = None
        self._trial = k
        self._next = 0
        # Capture this trial's data: later reference / Δu messages apply to the next trial.
        n = ref.n
        self._n_samples, self._dt, self._dt_ns = n, ref.dt, ref.dt_ns
        self._r = ref.position
        self._r_list = ref.position.tolist()
        self._rd_list = ref.velocity.tolist()
        self._trial_ff = self._ff
        self._ff_list = self._ff.tolist()
        if self._y.size != n:
            self._y, self._v, self._u_fb, self._u = (np.empty(n) for _ in range(4))
        for buf in (self._y, self._v, self._u_fb, self._u):
            buf.fill(0.0)
        self.ignored_states = 0
        self.counters.reset()
        self._faults_logged.clear()
        self._active = True

    def _publish_trial_data(self) -> None:
        n = self._n_samples
        signals = {
            't': np.arange(n) * self._dt,
            'r': self._r,
            'y': self._y,
            'v': self._v,
            'e': self._r - self._y,
            'u_fb': self._u_fb,
            'u_ff': self._trial_ff,
            'u': self._u,
        }
        c = self.counters
        self._data_pub.publish(to_multiarray(*encode_trial(self._trial, signals,
                                                           c.label_fields())))
        e = signals['e']
        peak = float(np.nanmax(np.abs(e))) if np.any(np.isfinite(e)) else math.nan
        if c.valid:
            log = self.get_logger().warn if not c.clean else self.get_logger().info
            log(f'trial {self._trial} done: max |e| {peak:.3e} m; lockstep: {c.summary()}')
        else:
            self.get_logger().error(
                f'trial {self._trial} INVALID (published with valid=0, lost samples are NaN; '
                f'the learner will not learn from it): max |e| {peak:.3e} m over the '
                f'received samples; lockstep: {c.summary()}')

    # ------------------------------------------------------------ hot path
    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        if not self._active:
            self.ignored_states += 1
            return
        n = self._next
        stamp_ns = stamp.sec * _NS_PER_S + stamp.nanosec
        if stamp_ns != n * self._dt_ns:
            self._unexpected_state(msg, stamp_ns)
            return
        try:
            y = msg.position[0]
            v = msg.velocity[0]
        except IndexError:
            self._bad_state(n, f'{len(msg.position)} position / {len(msg.velocity)} velocity '
                               'values, expected 1 each')
            return
        u_fb = self._pd.command(self._r_list[n] - y, self._rd_list[n] - v)
        u = u_fb + self._ff_list[n]
        if u - u != 0.0:  # NaN or ±inf: y or v not finite (Δu was checked finite)
            self._bad_state(n, f'non-finite position {y!r} m / velocity {v!r} m/s')
            return
        cmd = self._cmd
        cmd.header.stamp = stamp
        cmd.effort = [u]
        self._cmd_pub.publish(cmd)
        self._y[n] = y
        self._v[n] = v
        self._u_fb[n] = u_fb
        self._u[n] = u
        self._next = n + 1
        if n + 1 == self._n_samples:
            self._active = False
            self._publish_trial_data()

    # ------------------------------------------------ cold path: faults
    def _bad_state(self, n: int, what: str) -> None:
        c = self.counters
        c.bad += 1
        text = (f'trial {self._trial} sample {n}: bad state ({what}): not answered, not '
                f'stored ({c.bad} bad states this trial); waiting for a good state {n}')
        # Each different fault is logged at once (the first few per trial), repeats of a
        # flood are throttled; the count in the trial data label is always exact.
        if what not in self._faults_logged and len(self._faults_logged) < 10:
            self._faults_logged.add(what)
            self.get_logger().error(text)
        else:
            self.get_logger().error(text, throttle_duration_sec=1.0)

    def _unexpected_state(self, msg: JointState, stamp_ns: int) -> None:
        n = self._next
        dt_ns = self._dt_ns
        c = self.counters
        m, off_grid = divmod(stamp_ns, dt_ns)
        if off_grid:
            self._bad_state(n, f'stamp {stamp_ns / 1e9:.9f} s is not a multiple of dt')
            return
        if n > 0 and m == n - 1:
            # A repeat of the state we answered (the plant resends state 0 while our
            # command may have been lost in discovery): answer it again, identically.
            same = (len(msg.position) == 1 and len(msg.velocity) == 1
                    and msg.position[0] == self._y[n - 1] and msg.velocity[0] == self._v[n - 1])
            if not same:
                c.bad += 1
                c.conflicts += 1
                self.get_logger().error(
                    f'trial {self._trial}: a second state {n - 1} with different values '
                    f'(position {list(msg.position)} vs {self._y[n - 1]!r} m): is a second '
                    'plant publishing? Not answered; the trial is marked invalid')
                return
            c.dup += 1
            cmd = self._cmd
            cmd.header.stamp = msg.header.stamp
            cmd.effort = [float(self._u[n - 1])]
            self._cmd_pub.publish(cmd)
            if n > 1:  # a resend of state 0 is part of the start-up handshake
                self.get_logger().warn(
                    f'trial {self._trial}: duplicate state {n - 1} answered again with the '
                    f'same command ({c.dup} duplicates this trial)', throttle_duration_sec=1.0)
            return
        if m < n or m >= self._n_samples:
            c.stale += 1
            self.get_logger().warn(
                f'trial {self._trial}: stale state {m} ({stamp_ns / 1e9:.6f} s) ignored, '
                f'expected state {n}; {c.stale} stale this trial', throttle_duration_sec=1.0)
            return
        # m > n: states n .. m−1 never arrived. Never integrate over the gap: mark the
        # lost samples NaN, the trial invalid, and answer state m so the loop goes on.
        lost = m - n
        c.lost += lost
        for buf in (self._y, self._v, self._u_fb, self._u):
            buf[n:m] = np.nan
        self.get_logger().error(
            f'trial {self._trial}: state {m} arrived while expecting {n}: {lost} state(s) '
            f'lost ({c.lost} this trial); samples {n}..{m - 1} are NaN and the trial will be '
            'published with valid=0 (not learned)')
        self._next = m
        self._on_state(msg)


def main(args: list[str] | None = None) -> int:
    """Run pd_controller; exit code 1 on a bad configuration."""
    if init_or_exit(args, 'pd_controller'):
        return 1
    node = None
    try:
        node = PDControllerNode()
        executor = fast_executor()
        executor.add_node(node)
        spin_until_shutdown(executor)
    except ParameterError as exc:
        return exit_on_parameter_error(exc, 'pd_controller')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
