"""jtc_sim: a stand-in for ros2_control's joint_trajectory_controller (effort
command interface) driving the simulated slider in wall-clock time.

Thin adapter over :mod:`slider_sim.jtc` and :mod:`slider_sim.plant`; the physics
parameters are slider_sim's own ParamSpecs (imported, not copied).

Topics (relative names; in the root namespace as on a ros2_control robot):
- sub ``<controller_name>/joint_trajectory`` (trajectory_msgs/JointTrajectory):
  the trajectory to follow; points carry positions [m], velocities [m/s],
  optional accelerations [m/s²] and optional ``effort`` [N], the feed-forward
  added to the PD output. ``header.stamp`` 0 = start at the next update.
- pub ``joint_states`` (sensor_msgs/JointState) at every update (1/dt_s): stamp
  = node-clock time of the sample, position [m], velocity [m/s], effort [N]
  commanded from that sample.
- pub ``~/status`` (latched std_msgs/String) after each trajectory's last point:
  ``trajectory=<k>;updates=..;missed_samples=..;late_p50_us=..;late_p99_us=..;
  late_max_us=..`` (missed samples = samples without an update of their own).

The update loop runs in its own thread, sleeping to each sample time n·dt of the
monotonic clock (:class:`slider_sim.sample_clock.SampleClock`, shared with slider_sim's
wall-clock mode); an update that wakes late integrates the plant over the samples it
missed with the held effort (see :mod:`slider_sim.jtc`).
"""
from __future__ import annotations

import os
import sys
import threading

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ilc_motion_common import jtc_topics, qos, topics
from ilc_motion_common.executors import run_node
from ilc_motion_common.params import (ParameterError, ParamSpec, declare_parameters,
                                      spec_defaults)
from slider_sim import slider_sim_node
from slider_sim.sample_clock import SampleClock
from slider_sim.jtc import (INTERPOLATION_METHODS, JTCGains, JTCStandIn, SampledTrajectory,
                            TrialDisturbance)

#: slider_sim's physics parameters used here (taken from slider_sim_node.PARAMETERS).
PHYSICS_NAMES = ('model', 'dt_s', 'substeps', 'mass_kg', 'motor_constant_n_per_a',
                 'viscous_friction_ns_per_m', 'coulomb_friction_n', 'coulomb_slope_s_per_m',
                 'motor_mass_kg', 'belt_stiffness_n_per_m', 'belt_damping_ns_per_m',
                 'frame_mass_kg', 'frame_stiffness_n_per_m', 'frame_damping_ns_per_m',
                 'disturbance_force_n', 'disturbance_start_s', 'noise_std_m', 'noise_seed',
                 'current_limit_a', 'initial_position_m')


def physics_specs() -> tuple[ParamSpec, ...]:
    """The physics subset of slider_sim's ParamSpecs (KeyError if one is gone)."""
    by_name = {s.name: s for s in slider_sim_node.PARAMETERS}
    return tuple(by_name[name] for name in PHYSICS_NAMES)


#: Parameters of jtc_sim: the one home of their defaults (config/jtc_sim.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = physics_specs() + (
    ParamSpec('controller_name', jtc_topics.DEFAULT_CONTROLLER, 'controller name: the '
              'trajectory topic is <controller_name>/joint_trajectory'),
    ParamSpec('joint', topics.SLIDER_JOINT, 'name of the (prismatic) joint'),
    ParamSpec('gains_p', jtc_topics.DEFAULT_GAIN_P_N_PER_M, 'JTC gains.<joint>.p [N/m]',
              0.0, 1e9),
    ParamSpec('gains_d', jtc_topics.DEFAULT_GAIN_D_NS_PER_M, 'JTC gains.<joint>.d [N·s/m]',
              0.0, 1e9),
    ParamSpec('ff_velocity_scale', 0.0, 'JTC gains.<joint>.ff_velocity_scale [N·s/m]',
              -1e9, 1e9),
    ParamSpec('interpolation_method', 'splines', 'JTC interpolation_method',
              choices=INTERPOLATION_METHODS),
    ParamSpec('allow_nonzero_velocity_at_trajectory_end', False, 'JTC parameter of that name'),
    ParamSpec('thread_priority', 0, 'SCHED_FIFO priority of the update thread, as '
              "controller_manager's thread_priority (0 = normal scheduling; needs "
              'CAP_SYS_NICE, else a warning and normal scheduling)', 0, 99),
)

_NS = 1_000_000_000


class JTCSimNode(Node):
    """Trajectory in, /joint_states out, PD + effort feed-forward on the plant."""

    def __init__(self) -> None:
        super().__init__('jtc_sim')
        p = declare_parameters(self, PARAMETERS)
        # slider_sim's defaults for what jtc_sim does not declare (e.g. the varying
        # disturbances: off), then this node's values
        physics = {**spec_defaults(slider_sim_node.PARAMETERS), **p}
        physics['disturbance_force_n'] = 0.0  # timed per trajectory instead (below)
        try:
            sim = slider_sim_node.build_simulation(physics).joints[0]  # one joint
            gains = JTCGains(p['gains_p'], p['gains_d'], p['ff_velocity_scale'])
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        dist = None
        if p['disturbance_force_n'] != 0.0:
            dist = TrialDisturbance(p['disturbance_force_n'], p['disturbance_start_s'])
            sim.disturbance = dist
        self._jtc = JTCStandIn(sim, [p['joint']], [gains], p['motor_constant_n_per_a'],
                               p['interpolation_method'], dist)
        self._joint = p['joint']
        self._priority = p['thread_priority']
        self._allow_nonzero_end = p['allow_nonzero_velocity_at_trajectory_end']
        self._dt_ns = int(round(p['dt_s'] * 1e9))
        self._lock = threading.Lock()
        self._count = 0                   # trajectories accepted
        self._active_end_ns: int | None = None
        self._late_ns: list[int] = []
        self._missed_at_start = 0
        self._updates_at_start = 0
        self._state = JointState()
        self._state.name = [self._joint]
        # Reliable, KEEP_LAST 20000 (20 s at 1 kHz): a reader that falls behind loses
        # nothing the writer could still resend.
        self._js_pub = self.create_publisher(
            JointState, jtc_topics.JOINT_STATES,
            QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE))
        self._status_pub = self.create_publisher(String, '~/status', qos.LATCHED)
        topic = jtc_topics.trajectory_topic(p['controller_name'])
        self.create_subscription(JointTrajectory, topic, self._on_trajectory,
                                 QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                            reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.VOLATILE))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='jtc-update', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"ready: joint {self._joint!r} on {self.resolve_topic_name(topic)}, "
            f"{1e9 / self._dt_ns:.0f} Hz, p {gains.p} N/m, d {gains.d} N·s/m, "
            f"{p['model']} plant, disturbance {p['disturbance_force_n']} N from "
            f"{p['disturbance_start_s']} s of each trajectory")

    # --------------------------------------------------------------- input
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            traj = self._trajectory_from_msg(msg)
        except ValueError as exc:
            self.get_logger().error(f'trajectory rejected: {exc}')
            return
        with self._lock:
            self._jtc.set_trajectory(traj)
        self.get_logger().info(f'trajectory accepted: {len(msg.points)} points, '
                               f'{traj.duration_s:.3f} s, start '
                               f'{"next update" if not traj.start_ns else traj.start_ns / 1e9}')

    def _trajectory_from_msg(self, msg: JointTrajectory) -> SampledTrajectory:
        """Check a message as the JTC's validate_trajectory_msg does (the subset that
        applies to one joint), then build the sampled trajectory.
        """
        names = list(msg.joint_names)
        if names != [self._joint]:
            raise ValueError(f"joint_names {names} do not match the controller's "
                             f'[{self._joint!r}]')
        pts = msg.points
        if not pts:
            raise ValueError('empty trajectory')
        m = len(pts)
        tfs = np.empty(m, dtype=np.int64)
        pos = np.empty(m)
        vel = np.empty(m) if all(len(q.velocities) for q in pts) else None
        acc = np.empty(m) if all(len(q.accelerations) for q in pts) else None
        eff = np.empty(m) if all(len(q.effort) for q in pts) else None
        for i, q in enumerate(pts):
            if len(q.positions) != 1:
                raise ValueError(f'point {i} has {len(q.positions)} positions, expected 1 '
                                 '(allow_integration_in_goal_trajectories is not mirrored)')
            for field, arr in (('velocities', vel), ('accelerations', acc), ('effort', eff)):
                values = getattr(q, field)
                if len(values) not in (0, 1):
                    raise ValueError(f'point {i} has {len(values)} {field}, expected 0 or 1')
                if arr is not None:
                    arr[i] = values[0]
            pos[i] = q.positions[0]
            tfs[i] = q.time_from_start.sec * _NS + q.time_from_start.nanosec
        if not self._allow_nonzero_end and vel is not None and abs(vel[-1]) > 1.2e-7:
            raise ValueError(f'last point velocity {vel[-1]} is not 0 '
                             '(allow_nonzero_velocity_at_trajectory_end is false)')
        start = msg.header.stamp.sec * _NS + msg.header.stamp.nanosec
        if start and start + int(tfs[-1]) < self.get_clock().now().nanoseconds:
            raise ValueError('trajectory ends in the past (header.stamp + last time_from_start)')
        return SampledTrajectory(tfs, pos, vel, acc, eff, start_ns=start)

    # ---------------------------------------------------------- update loop
    def _set_priority(self) -> None:
        if not self._priority:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._priority))
        except (OSError, AttributeError) as exc:
            self.get_logger().warn(f'update thread stays on normal scheduling: SCHED_FIFO '
                                   f'{self._priority} refused ({exc})')
        else:
            self.get_logger().info(f'update thread on SCHED_FIFO priority {self._priority}')

    def _loop(self) -> None:
        self._set_priority()
        dt = self._dt_ns
        jtc = self._jtc
        clock = SampleClock(dt)
        t0_clock = self.get_clock().now().nanoseconds
        n_next = 1
        state = self._state
        stamp = state.header.stamp
        try:
            while not self._stop.is_set():
                target = clock.due_ns(n_next)
                now = clock.sleep_until(n_next)
                n = clock.sample_at(now)
                t_ns = t0_clock + n * dt
                with self._lock:
                    fresh = jtc.has_pending
                    y, v, effort = jtc.update(n, t_ns)
                    if fresh:
                        self._begin_trajectory()
                    if self._active_end_ns is not None:
                        self._late_ns.append(now - target)
                        if t_ns >= self._active_end_ns:
                            self._end_trajectory()
                stamp.sec, stamp.nanosec = divmod(t_ns, _NS)
                state.position = [y]
                state.velocity = [v]
                state.effort = [effort]
                self._js_pub.publish(state)
                n_next = n + 1
        except Exception as exc:  # pragma: no cover - surfaced in the log
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f'update loop stopped: {exc!r}')

    def _begin_trajectory(self) -> None:
        if self._active_end_ns is not None:
            self._end_trajectory()
        self._count += 1
        self._active_end_ns = self._jtc.active_start_ns + int(
            round(self._jtc.active.duration_s * 1e9))
        self._late_ns = []
        self._missed_at_start = self._jtc.missed_samples
        self._updates_at_start = self._jtc.updates

    def _end_trajectory(self) -> None:
        late = np.asarray(self._late_ns, dtype=float) / 1e3 if self._late_ns else np.zeros(1)
        fields = [f'trajectory={self._count}',
                  f'updates={self._jtc.updates - self._updates_at_start}',
                  f'missed_samples={self._jtc.missed_samples - self._missed_at_start}',
                  f'late_p50_us={np.percentile(late, 50):.0f}',
                  f'late_p99_us={np.percentile(late, 99):.0f}',
                  f'late_max_us={late.max():.0f}']
        self._active_end_ns = None
        self._status_pub.publish(String(data=';'.join(fields)))
        self.get_logger().info('trajectory done: ' + ';'.join(fields))

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run jtc_sim; exit code 1 on a bad configuration."""
    return run_node(JTCSimNode, 'jtc_sim', args)


if __name__ == '__main__':
    sys.exit(main())
