"""A stand-in for ros2_control's joint_trajectory_controller (JTC) with an effort
command interface, driving the simulated slider. Pure numpy / Python (no rclpy).

What it mirrors of ros2_controllers' JTC (read from its source, jazzy branch,
``joint_trajectory_controller.cpp`` ``update()`` and ``trajectory.cpp``):

- Sampling: ``interpolation_method: splines`` picks per segment linear
  (positions only), cubic (positions + velocities) or quintic (positions,
  velocities, accelerations) interpolation; effort is interpolated linearly;
  ``none`` forwards the segment's next point. Before the first point it
  interpolates from the state at the first update ("point before the
  trajectory"); past the last point it holds the last point, effort included.
- Start time: ``header.stamp`` 0 means "at the first update after receipt";
  otherwise the trajectory starts at that time (earlier updates interpolate
  from the state before it). A new trajectory replaces the current one at the
  next update.
- Update at time t (trajectory time traj_t = t): desired = sample(traj_t),
  next = sample(traj_t + period);
  ``effort = ff_velocity_scale·next.velocity + next.effort + p·e + d·ė`` with
  e = desired.position − y, ė = desired.velocity − v (``gains.<joint>.p/d``; the
  integral gain is 0 here, so ``i``, ``i_clamp`` are not modelled).
- Hold: before any trajectory, the position at start-up (velocity 0) is held.
- Several joints (``joints``): each joint has its own gains and its own effort
  law; a trajectory is checked as ``validate_trajectory_msg`` does and put in the
  controller's joint order as ``sort_to_local_joint_order`` does
  (:func:`trajectory_from_points`): its joint_names may be the controller's in any
  order; a subset only with ``allow_partial_joints_goal`` (the missing joints hold
  their current position, velocity / acceleration / effort 0, as
  ``fill_partial_goal`` does), else refused.

The plant is driven in real (wall-clock) time on a grid of samples n·dt: an
update at sample n first integrates the plant from the previous update's sample
to n with the effort held (zero-order hold, as a drive holds its last command),
so a late update leaves the plant running on the old command, as on hardware.
The effort [N] becomes the motor current i = F/km (the drive's torque constant).

The plant: slider_sim's ``MultiAxisSimulation`` (one ``SliderSimulation`` per
joint, optional force coupling), or anything with its interface ``dt``,
``measurement() -> (positions (n,), velocities (n,))`` and ``step(currents (n,))``;
a one-axis ``SliderSimulation`` or a list of them is wrapped in one. The trajectory
(checks, joint order, sampling): :mod:`slider_sim.jtc_trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence


from ilc_model.multi_axis import MultiAxisSimulation
from ilc_model.simulation import SliderSimulation

from .jtc_trajectory import INTERPOLATION_METHODS, Point, SampledTrajectory

__all__ = ['JTCGains', 'jtc_effort', 'JTCStandIn', 'TrialDisturbance']


@dataclass(frozen=True)
class JTCGains:
    """Per-joint gains as the JTC's ``gains.<joint>``: p [N/m], d [N·s/m],
    ff_velocity_scale [N·s/m] (JTC default 0).
    """

    p: float
    d: float
    ff_velocity_scale: float = 0.0

    def __post_init__(self) -> None:
        for name in ('p', 'd', 'ff_velocity_scale'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f'gains.{name} must be a finite number, got {value!r}')


def jtc_effort(gains: JTCGains, e_position: float, e_velocity: float,
               next_velocity: float, next_effort: float) -> float:
    """The JTC's effort command [N]: ff_velocity_scale·ṙ_next + effort_next + p·e + d·ė."""
    return (gains.ff_velocity_scale * next_velocity + next_effort
            + gains.p * e_position + gains.d * e_velocity)


class TrialDisturbance:
    """The repeating step force of slider_sim (``force_n`` [N] from ``start_s`` [s]),
    timed from the start of each trajectory (a process force that recurs with the
    task) and applied until the trajectory's last point; plant time [s] in.
    """

    def __init__(self, force_n: float, start_s: float) -> None:
        self.force_n = float(force_n)
        self.start_s = float(start_s)
        self.window: tuple[float, float] | None = None  # plant time of [start, end]

    def force_at(self, t: float) -> float:
        w = self.window
        if w is None or not (w[0] + self.start_s <= t < w[1]):
            return 0.0
        return self.force_n


def _as_plant(sim: Any, names: Sequence[str]) -> Any:
    """A one-axis simulation or a list of them (one per joint) -> a
    :class:`ilc_model.multi_axis.MultiAxisSimulation` of ``names`` without coupling; a
    multi-axis object as it is.
    """
    if isinstance(sim, SliderSimulation):
        return MultiAxisSimulation([sim], list(names))
    if isinstance(sim, (list, tuple)):
        return MultiAxisSimulation(sim, list(names))
    return sim


def _per_joint(value: Any, n: int, name: str) -> tuple[Any, ...]:
    """A value for every joint, or one per joint (a sequence of n)."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f'{name}: {len(value)} values for {n} joints')
        return tuple(value)
    return (value,) * n


class JTCStandIn:
    """Update loop of the stand-in (one call per controller update).

    Args:
        sim: the plant of the joints (see the module docstring; a single
            ``SliderSimulation`` is one joint, a list one per joint). Never reset
            here: the plant runs on between trajectories, as a machine does.
        joint_names: the controlled joints, in the controller's order (n).
        gains: per joint (n).
        motor_constant_n_per_a: km [N/A], one for all or one per joint:
            current i_j = effort_j / km_j.
        interpolation_method: 'splines' or 'none'.
        disturbance: a :class:`TrialDisturbance` the sim was built with (one
            joint), or one per joint (None where there is none), or None.
    """

    def __init__(self, sim: Any, joint_names: Sequence[str], gains: Sequence[JTCGains],
                 motor_constant_n_per_a: float | Sequence[float],
                 interpolation_method: str = 'splines',
                 disturbance: TrialDisturbance | Sequence[TrialDisturbance | None] | None = None
                 ) -> None:
        n = len(joint_names)
        if n == 0 or len(set(joint_names)) != n:
            raise ValueError(f'joint_names must be distinct and non-empty, got '
                             f'{list(joint_names)}')
        if len(gains) != n:
            raise ValueError(f'{len(gains)} gains for {n} joints {list(joint_names)}')
        if interpolation_method not in INTERPOLATION_METHODS:
            raise ValueError(f'interpolation_method must be one of {INTERPOLATION_METHODS}, '
                             f'got {interpolation_method!r}')
        self.sim = _as_plant(sim, joint_names)
        self.names = tuple(joint_names)
        self.gains = tuple(gains)
        self.km = tuple(float(k) for k in _per_joint(motor_constant_n_per_a, n,
                                                     'motor_constant_n_per_a'))
        self.method = interpolation_method
        self.dt = float(self.sim.dt)
        self.dt_ns = int(round(self.dt * 1e9))
        self.disturbances = tuple(d for d in _per_joint(disturbance, n, 'disturbance')
                                  if d is not None)
        self.efforts = [0.0] * n       # held commands [N]
        self.n = 0                     # sample of the last update
        self.missed_samples = 0        # samples integrated without an update of their own
        self.updates = 0
        ys, _ = self.sim.measurement()
        if len(ys) != n:
            raise ValueError(f'the plant has {len(ys)} joints, joint_names {n}')
        self.positions = list(ys)      # the state read at the last update [m]
        zero = (0.0,) * n
        self.hold = Point(tuple(ys), zero, zero, zero)
        self.active: SampledTrajectory | None = None
        self._pending: SampledTrajectory | None = None
        self.active_start_ns = 0

    @property
    def has_pending(self) -> bool:
        """A trajectory waits for the next update."""
        return self._pending is not None

    def set_trajectory(self, traj: SampledTrajectory) -> None:
        """Replace the trajectory at the next update (the JTC's realtime buffer);
        its columns are the controller's joints in order (:func:`trajectory_from_points`).
        """
        if traj.joints != len(self.names):
            raise ValueError(f'the trajectory has {traj.joints} joints, the controller '
                             f'{len(self.names)}')
        self._pending = traj

    def update(self, n: int, time_ns: int) -> tuple[list[float], list[float], list[float]]:
        """Controller update at driver sample ``n`` (>= the last one), clock time
        ``time_ns`` [ns] of that sample. Returns per joint (positions [m],
        velocities [m/s], efforts [N]): the state read at sample n and the effort
        commanded from it.
        """
        if n < self.n:
            raise ValueError(f'update for sample {n} after sample {self.n}')
        step = self.sim.step
        currents = [f / k for f, k in zip(self.efforts, self.km)]
        for _ in range(n - self.n):
            step(currents)
        if n - self.n > 1:
            self.missed_samples += n - self.n - 1
        self.n = n
        self.updates += 1
        ys, vs = self.sim.measurement()
        self.positions = list(ys)
        if self._pending is not None:
            traj, self._pending = self._pending, None
            traj.before = Point(tuple(ys), tuple(vs), (0.0,) * len(ys), tuple(self.efforts))
            start = traj.start_ns if traj.start_ns else time_ns
            traj.before_s = (time_ns - start) * 1e-9
            self.active, self.active_start_ns = traj, start
            t0 = n * self.dt + (start - time_ns) * 1e-9
            for dist in self.disturbances:
                dist.window = (t0, t0 + traj.duration_s)
        if self.active is None:
            desired = nxt = self.hold
        else:
            t_s = (time_ns - self.active_start_ns) * 1e-9
            desired = self.active.sample(t_s, self.method)
            nxt = self.active.sample(t_s + self.dt, self.method, advance=False)
        self.efforts = [jtc_effort(g, desired.positions[j] - ys[j],
                                   desired.velocities[j] - vs[j],
                                   nxt.velocities[j], nxt.effort[j])
                        for j, g in enumerate(self.gains)]
        return list(ys), list(vs), list(self.efforts)
