"""jtc_sim: a stand-in for ros2_control's joint_trajectory_controller (effort
command interface) driving the simulated slider's joints in wall-clock time.

Thin adapter over :mod:`slider_sim.jtc` and :mod:`ilc_model.multi_axis`; the physics
parameters are slider_sim's own ParamSpecs (imported, not copied), read per joint
(``params.joint_values``). Joints: ``joint_names`` (the JTC's ``joints``); gains
per joint as the JTC's, ``gains.<joint>.p`` / ``.d`` / ``.ff_velocity_scale``
(:func:`gain_specs`). The old one-joint parameter ``joint`` is refused with a
message naming ``joint_names``.

Topics (relative names; in the root namespace as on a ros2_control robot):
- sub ``<controller_name>/joint_trajectory`` (trajectory_msgs/JointTrajectory):
  the trajectory to follow; points carry positions [m], velocities [m/s],
  optional accelerations [m/s²] and optional ``effort`` [N], the feed-forward
  added to the PD output, one value per joint of its joint_names (the
  controller's joints in any order, or a subset with ``allow_partial_joints_goal``;
  checked by :func:`slider_sim.jtc_trajectory.trajectory_from_points`). ``header.stamp`` 0 =
  start at the next update.
- pub ``joint_states`` (sensor_msgs/JointState) at every update (1/dt_s): stamp
  = node-clock time of the sample, name = joint_names, per joint position [m],
  velocity [m/s], effort [N] commanded from that sample; with ``graph_key_file``
  ``header.frame_id`` = ``"<k>:<tag>"`` (the graph key's state tag, k the trajectories
  taken so far), else '' as a real driver's (docs/REAL_DRIVER.md).
- pub ``~/status`` (latched std_msgs/String) after each trajectory's last point:
  ``trajectory=<k>;updates=..;missed_samples=..;late_p50_us=..;late_p99_us=..;
  late_max_us=..`` (missed samples = samples without an update of their own).

The update loop runs in its own thread, sleeping to each sample time n·dt of the
monotonic clock (:class:`slider_sim.sample_clock.SampleClock`, shared with slider_sim's
wall-clock mode); an update that wakes late integrates the plant over the samples it
missed with the held effort (see :mod:`slider_sim.jtc`).
"""
from __future__ import annotations

import dataclasses
import os
import sys
import threading

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ilc_motion_common import jtc_topics, qos
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_auth import sample_frame_id
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC, load_node_key
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, ParamSpec,
                                      declare_parameters, joint_names_problems, joint_values,
                                      spec_defaults)
from slider_sim import sim_params
from ilc_model.multi_axis import MultiAxisSimulation
from slider_sim.sample_clock import SampleClock
from slider_sim.jtc import JTCGains, JTCStandIn, TrialDisturbance
from slider_sim.jtc_trajectory import (INTERPOLATION_METHODS, SampledTrajectory,
                                       trajectory_from_points)

#: slider_sim's physics parameters used here (taken from sim_params.PARAMETERS).
PHYSICS_NAMES = ('model', 'dt_s', 'substeps', 'mass_kg', 'motor_constant_n_per_a',
                 'viscous_friction_ns_per_m', 'coulomb_friction_n', 'coulomb_slope_s_per_m',
                 'motor_mass_kg', 'belt_stiffness_n_per_m', 'belt_damping_ns_per_m',
                 'frame_mass_kg', 'frame_stiffness_n_per_m', 'frame_damping_ns_per_m',
                 'disturbance_force_n', 'disturbance_start_s', 'noise_std_m', 'noise_seed',
                 'current_limit_a', 'initial_position_m', 'force_coupling')


#: Physics shared by all joints (one update loop, the coupling); every other one is
#: per joint.
SHARED_PHYSICS = ('dt_s', 'substeps', 'force_coupling')


def physics_specs() -> tuple[ParamSpec, ...]:
    """The physics subset of slider_sim's ParamSpecs (KeyError if one is gone), each
    settable per joint (``<joint>.mass_kg``) except :data:`SHARED_PHYSICS`.
    """
    by_name = {s.name: s for s in sim_params.PARAMETERS}
    return tuple(by_name[name] if name in SHARED_PHYSICS
                 else dataclasses.replace(by_name[name], per_joint=True)
                 for name in PHYSICS_NAMES)


#: Parameters of jtc_sim: the one home of their defaults (config/jtc_sim.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = physics_specs() + (
    JOINT_NAMES_SPEC,
    ParamSpec('controller_name', jtc_topics.DEFAULT_CONTROLLER, 'controller name: the '
              'trajectory topic is <controller_name>/joint_trajectory'),
    ParamSpec('interpolation_method', 'splines', 'JTC interpolation_method',
              choices=INTERPOLATION_METHODS),
    ParamSpec('allow_nonzero_velocity_at_trajectory_end', False, 'JTC parameter of that name'),
    ParamSpec('allow_partial_joints_goal', False, 'JTC parameter of that name: accept a '
              'trajectory for a subset of the joints (the others hold their position)'),
    ParamSpec('thread_priority', 0, 'SCHED_FIFO priority of the update thread, as '
              "controller_manager's thread_priority (0 = normal scheduling; needs "
              'CAP_SYS_NICE, else a warning and normal scheduling)', 0, 99),
    dataclasses.replace(KEY_PARAM_SPEC, description=(
        "file holding the graph key: joint_states are tagged with it in header.frame_id "
        "(\"<k>:<tag>\", k the trajectories taken), so that a jtc_learner with the key and "
        "real_driver false takes them; the trajectory input is not checked, as a real "
        "JTC's ('' = untagged joint_states, as a real driver's: docs/REAL_DRIVER.md)")),
)

#: The JTC's per-joint gains (``gains.<joint>.<name>``): default, unit, range.
GAINS: tuple[tuple[str, float, str, float, float], ...] = (
    ('p', jtc_topics.DEFAULT_GAIN_P_N_PER_M, 'N/m', 0.0, 1e9),
    ('d', jtc_topics.DEFAULT_GAIN_D_NS_PER_M, 'N·s/m', 0.0, 1e9),
    ('ff_velocity_scale', 0.0, 'N·s/m', -1e9, 1e9),
)


def gain_specs(joint_names) -> tuple[ParamSpec, ...]:
    """``gains.<joint>.p`` / ``.d`` / ``.ff_velocity_scale`` of each joint, the JTC's
    parameter layout (params file: ``gains: {x: {p: 1000.0, d: 20.0}}``); the
    defaults are the slider's lockstep PD in N (jtc_topics), not the JTC's 0.
    """
    return tuple(ParamSpec(f'gains.{joint}.{name}', default,
                           f'JTC gains.<joint>.{name} [{unit}] of joint {joint}', lo, hi)
                 for joint in joint_names for name, default, unit, lo, hi in GAINS)


def plant_simulation(values: dict) -> tuple[MultiAxisSimulation, list[TrialDisturbance | None]]:
    """The plant of every joint (slider_sim's ``build_simulation``: per-joint physics,
    ``force_coupling``) from jtc_sim's parameter values, and per joint the step
    disturbance timed from each trajectory's start (None where there is none).
    """
    # slider_sim's defaults for what jtc_sim does not declare (e.g. the varying
    # disturbances: off), then this node's values
    physics = {**spec_defaults(sim_params.PARAMETERS), **values}
    names = list(physics[JOINT_NAMES_SPEC.name])
    per_joint = [joint_values(physics, j) for j in names]
    for j in names:   # timed per trajectory instead (below)
        physics[f'{j}.disturbance_force_n'] = 0.0
    physics['disturbance_force_n'] = 0.0
    sim = sim_params.build_simulation(physics)
    dists: list[TrialDisturbance | None] = []
    for axis, v in zip(sim.joints, per_joint):
        dist = None
        if v['disturbance_force_n'] != 0.0:
            dist = TrialDisturbance(v['disturbance_force_n'], v['disturbance_start_s'])
            axis.disturbance = dist
            axis.reset(0)   # a SliderSimulation takes its disturbance at reset
        dists.append(dist)
    return sim, dists


def _joint_names_given(node: Node) -> list:
    """joint_names as overridden on the command line / params file (or the default),
    read before declaring, to declare each joint's gains.
    """
    over = getattr(node, '_parameter_overrides', {})
    if 'joint' in over:
        raise ParameterError([f"joint = {over['joint'].value!r}: the parameter 'joint' was "
                              f"replaced by 'joint_names' (a list): set joint_names: "
                              f"[{over['joint'].value!r}]"], node.get_fully_qualified_name())
    names = (over[JOINT_NAMES_SPEC.name].value if JOINT_NAMES_SPEC.name in over
             else JOINT_NAMES_SPEC.default)
    return list(names) if not joint_names_problems(names) else []


_NS = 1_000_000_000


class JTCSimNode(Node):
    """Trajectory in, /joint_states out, PD + effort feed-forward on the plant."""

    def __init__(self) -> None:
        super().__init__('jtc_sim')
        p = declare_parameters(self, PARAMETERS + gain_specs(_joint_names_given(self)))
        self._joints = list(p[JOINT_NAMES_SPEC.name])
        try:
            sim, dists = plant_simulation(p)
            gains = [JTCGains(*(p[f'gains.{joint}.{name}'] for name, *_ in GAINS))
                     for joint in self._joints]
            km = [joint_values(p, joint)['motor_constant_n_per_a'] for joint in self._joints]
            self._jtc = JTCStandIn(sim, self._joints, gains, km, p['interpolation_method'],
                                   dists)
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._priority = p['thread_priority']
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._allow_nonzero_end = p['allow_nonzero_velocity_at_trajectory_end']
        self._allow_partial = p['allow_partial_joints_goal']
        self._dt_ns = int(round(p['dt_s'] * 1e9))
        self._lock = threading.Lock()
        self._count = 0                   # trajectories accepted
        self._active_end_ns: int | None = None
        self._late_ns: list[int] = []
        self._missed_at_start = 0
        self._updates_at_start = 0
        self._state = JointState()
        self._state.name = list(self._joints)
        # Reliable, KEEP_LAST 20000 (20 s at 1 kHz): a reader that falls behind loses
        # nothing the writer could still resend.
        self._js_pub = self.create_publisher(JointState, jtc_topics.JOINT_STATES, qos.STREAM)
        self._status_pub = self.create_publisher(String, '~/status', qos.LATCHED)
        topic = jtc_topics.trajectory_topic(p['controller_name'])
        self.create_subscription(JointTrajectory, topic, self._on_trajectory,
                                 qos.JTC_TRAJECTORY)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='jtc-update', daemon=True)
        self._thread.start()
        per_joint = '; '.join(
            f"{j}: p {g.p} N/m, d {g.d} N·s/m, {joint_values(p, j)['model']} plant, "
            f"disturbance {joint_values(p, j)['disturbance_force_n']} N from "
            f"{joint_values(p, j)['disturbance_start_s']} s of each trajectory"
            for j, g in zip(self._joints, gains))
        self.get_logger().info(
            f'ready: joints {self._joints} on {self.resolve_topic_name(topic)}, '
            f'{1e9 / self._dt_ns:.0f} Hz; {per_joint}')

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
        """Check a message as the JTC's validate_trajectory_msg does and put it in the
        controller's joint order (:func:`slider_sim.jtc_trajectory.trajectory_from_points`).
        """
        pts = msg.points
        with self._lock:
            current = list(self._jtc.positions)
        return trajectory_from_points(
            self._joints, list(msg.joint_names),
            [q.time_from_start.sec * _NS + q.time_from_start.nanosec for q in pts],
            [q.positions for q in pts], [q.velocities for q in pts],
            [q.accelerations for q in pts], [q.effort for q in pts],
            msg.header.stamp.sec * _NS + msg.header.stamp.nanosec,
            now_ns=self.get_clock().now().nanoseconds, current_positions=current,
            allow_partial_joints_goal=self._allow_partial,
            allow_nonzero_velocity_at_trajectory_end=self._allow_nonzero_end)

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
                    ys, vs, efforts = jtc.update(n, t_ns)
                    if fresh:
                        self._begin_trajectory()
                    if self._active_end_ns is not None:
                        self._late_ns.append(now - target)
                        if t_ns >= self._active_end_ns:
                            self._end_trajectory()
                stamp.sec, stamp.nanosec = divmod(t_ns, _NS)
                state.position = ys
                state.velocity = vs
                state.effort = efforts
                if self._key is not None:   # one keyed BLAKE2b a sample
                    state.header.frame_id = sample_frame_id(self._count, self._key.joints_state_tag(
                        self._count, t_ns, ys, vs, efforts))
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
