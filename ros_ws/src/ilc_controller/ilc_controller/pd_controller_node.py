"""pd_controller: PD feedback plus learned feed-forward, in lockstep with slider_sim.

u_n = Kp·e_n + Kd·ė_n + Δu_k[n] [A], e = r − y, ė = ṙ − v (thin adapter over
:class:`ilc_controller.pd.PDController`).

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``reference`` (latched JointTrajectory): r, ṙ and N, dt.
- sub ``ilc/feedforward`` (latched Float64MultiArray): Δu_k tagged ``trial=<k>``.
- sub ``trial/start`` (UInt32): reset the buffers for trial k.
- sub ``slider/state`` (JointState): answer state n with command n (same stamp).
- pub ``slider/command`` (JointState, effort [i] A).
- pub ``ilc/trial_data`` (latched Float64MultiArray): the whole trial k after sample N−1.
"""
from __future__ import annotations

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
from ilc_motion_common.messages import from_multiarray, to_multiarray
from ilc_motion_common.params import (ParameterError, ParamSpec, declare_parameters,
                                      exit_on_parameter_error)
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
            self.get_logger().info(f'trial {k}: waiting for the feed-forward tagged {k} '
                                   f'(have {self._ff_k})')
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
        self._data_pub.publish(to_multiarray(*encode_trial(self._trial, signals)))
        self.get_logger().info(f'trial {self._trial} done: max |e| '
                               f'{float(np.max(np.abs(signals["e"]))):.3e} m')

    # ------------------------------------------------------------ hot path
    def _on_state(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        if not self._active:
            self.ignored_states += 1
            return
        n = self._next
        stamp_ns = stamp.sec * _NS_PER_S + stamp.nanosec
        if stamp_ns != n * self._dt_ns:
            self._unexpected_state(stamp_ns, stamp)
            return
        y = msg.position[0]
        v = msg.velocity[0]
        u_fb = self._pd.command(self._r_list[n] - y, self._rd_list[n] - v)
        u = u_fb + self._ff_list[n]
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

    def _unexpected_state(self, stamp_ns: int, stamp) -> None:
        n = self._next
        if n > 0 and stamp_ns == (n - 1) * self._dt_ns:
            # The plant resent the state we answered (our command may have been lost
            # while discovery completed): answer it again, identically.
            cmd = self._cmd
            cmd.header.stamp = stamp
            cmd.effort = [float(self._u[n - 1])]
            self._cmd_pub.publish(cmd)
            return
        self.ignored_states += 1
        self.get_logger().warn(
            f'trial {self._trial}: ignored state stamped {stamp_ns / 1e9:.6f} s, expected '
            f'sample {n} ({n * self._dt_ns / 1e9:.6f} s); {self.ignored_states} ignored so far',
            throttle_duration_sec=1.0)


def main(args: list[str] | None = None) -> int:
    """Run pd_controller; exit code 1 on a bad configuration."""
    rclpy.init(args=args)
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
