"""The trajectory of the JTC stand-in (:mod:`slider_sim.jtc`): a JointTrajectory's
points in the controller's joint order, checked as ros2_controllers' JTC checks them,
and sampled as it samples them (pure numpy / Python, no rclpy; the rules in
:mod:`slider_sim.jtc`'s docstring: "Sampling", "Start time", "Several joints").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ['Point', 'SampledTrajectory', 'INTERPOLATION_METHODS', 'trajectory_from_points',
           'LAST_VELOCITY_TOLERANCE']

INTERPOLATION_METHODS = ('splines', 'none')

#: The JTC's test of a zero last velocity: |v| > float epsilon is not zero.
LAST_VELOCITY_TOLERANCE = float(np.finfo(np.float32).eps)


@dataclass(frozen=True)
class Point:
    """A sampled state per joint: position, velocity, acceleration, effort (tuples)."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    accelerations: tuple[float, ...]
    effort: tuple[float, ...]


class SampledTrajectory:
    """A JointTrajectory's points, sampled as the JTC samples them.

    Args:
        time_from_start_ns: per point [ns], strictly increasing (M).
        positions: (M, J); velocities / accelerations / effort: (M, J) or None
            when the points carry none.
        start_ns: ``header.stamp`` [ns]; 0 = start at the first update.
    """

    def __init__(self, time_from_start_ns: Sequence[int] | np.ndarray, positions: np.ndarray,
                 velocities: np.ndarray | None = None, accelerations: np.ndarray | None = None,
                 effort: np.ndarray | None = None, start_ns: int = 0) -> None:
        self.tfs_ns = np.asarray(time_from_start_ns, dtype=np.int64)
        m = self.tfs_ns.size
        if m == 0:
            raise ValueError('a trajectory needs at least one point')
        if np.any(np.diff(self.tfs_ns) <= 0):
            i = int(np.flatnonzero(np.diff(self.tfs_ns) <= 0)[0]) + 1
            raise ValueError(f'time_from_start is not increasing at point {i}')
        self.pos = np.asarray(positions, dtype=float).reshape(m, -1)
        j = self.pos.shape[1]

        def opt(a: np.ndarray | None, name: str) -> np.ndarray | None:
            if a is None:
                return None
            a = np.asarray(a, dtype=float)
            if a.size == 0:
                return None
            if a.ndim == 1 and j == 1:
                a = a.reshape(m, 1)
            if a.shape != (m, j):
                raise ValueError(f'{name} must be ({m}, {j}), got {a.shape}')
            return a

        self.vel = opt(velocities, 'velocities')
        self.acc = opt(accelerations, 'accelerations')
        self.eff = opt(effort, 'effort')
        for name, a in (('positions', self.pos), ('velocities', self.vel),
                        ('accelerations', self.acc), ('effort', self.eff)):
            if a is not None and not np.all(np.isfinite(a)):
                raise ValueError(f'{name} hold non-finite values')
        self.start_ns = int(start_ns)
        self.joints = j
        self._pos_l = self.pos.tolist()
        self._vel_l = None if self.vel is None else self.vel.tolist()
        self._acc_l = None if self.acc is None else self.acc.tolist()
        self._eff_l = None if self.eff is None else self.eff.tolist()
        self._t_s = (self.tfs_ns * 1e-9).tolist()
        self._idx = 0
        self.before: Point | None = None   # state at the first update
        self.before_s = 0.0                # its time from start (<= 0 when early)

    @property
    def duration_s(self) -> float:
        """time_from_start of the last point [s]."""
        return self._t_s[-1]

    def point(self, i: int) -> Point:
        zero = (0.0,) * self.joints
        return Point(tuple(self._pos_l[i]),
                     zero if self._vel_l is None else tuple(self._vel_l[i]),
                     zero if self._acc_l is None else tuple(self._acc_l[i]),
                     zero if self._eff_l is None else tuple(self._eff_l[i]))

    def sample(self, t_s: float, method: str = 'splines', advance: bool = True) -> Point:
        """The state at ``t_s`` [s] from the trajectory's start (see the module doc).
        ``advance``: remember the segment (monotonic sampling, as the JTC's).
        """
        t = self._t_s
        if t_s < t[0]:
            if method == 'none' or self.before is None:
                return self.before if self.before is not None else self.point(0)
            return _interpolate(self.before_s, self.before, t[0], self.point(0), t_s,
                                self._vel_l is not None, False, self._eff_l is not None)
        last = len(t) - 1
        i = self._idx
        while i < last and t_s >= t[i + 1]:
            i += 1
        if advance:
            self._idx = i
        if i >= last:
            return self.point(last)
        if method == 'none':
            return self.point(i + 1)
        return _interpolate(t[i], self.point(i), t[i + 1], self.point(i + 1), t_s,
                            self._vel_l is not None, self._acc_l is not None,
                            self._eff_l is not None)


def _interpolate(ta: float, a: Point, tb: float, b: Point, ts: float, has_vel: bool,
                 has_acc: bool, has_eff: bool) -> Point:
    """JTC's ``interpolate_between_points``: linear / cubic / quintic in position,
    linear in effort.
    """
    T = tb - ta
    s = ts - ta
    if s < 0.0:
        s, has_vel, has_acc = 0.0, False, False
    if s > T:
        s, has_vel, has_acc = T, False, False
    pos, vel, acc, eff = [], [], [], []
    for k in range(len(a.positions)):
        p0, p1 = a.positions[k], b.positions[k]
        if has_eff:
            e0, e1 = a.effort[k], b.effort[k]
            eff.append(e0 + (e1 - e0) / T * s if T else e0)
        else:
            eff.append(0.0)
        if not has_vel and not has_acc:
            c1 = (p1 - p0) / T if T else 0.0
            pos.append(p0 + c1 * s)
            vel.append(c1)
            acc.append(0.0)
        elif has_vel and not has_acc:
            v0, v1 = a.velocities[k], b.velocities[k]
            c2 = (-3 * p0 + 3 * p1 - 2 * v0 * T - v1 * T) / T ** 2
            c3 = (2 * p0 - 2 * p1 + v0 * T + v1 * T) / T ** 3
            pos.append(p0 + v0 * s + c2 * s * s + c3 * s ** 3)
            vel.append(v0 + 2 * c2 * s + 3 * c3 * s * s)
            acc.append(2 * c2 + 6 * c3 * s)
        else:
            v0, v1 = a.velocities[k], b.velocities[k]
            a0, a1 = a.accelerations[k], b.accelerations[k]
            T2, T3, T4, T5 = T * T, T ** 3, T ** 4, T ** 5
            c2 = 0.5 * a0
            c3 = (-20 * p0 + 20 * p1 - 3 * a0 * T2 + a1 * T2 - 12 * v0 * T - 8 * v1 * T) / (2 * T3)
            c4 = ((30 * p0 - 30 * p1 + 3 * a0 * T2 - 2 * a1 * T2 + 16 * v0 * T + 14 * v1 * T)
                  / (2 * T4))
            c5 = (-12 * p0 + 12 * p1 - a0 * T2 + a1 * T2 - 6 * v0 * T - 6 * v1 * T) / (2 * T5)
            s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
            pos.append(p0 + v0 * s + c2 * s2 + c3 * s3 + c4 * s4 + c5 * s5)
            vel.append(v0 + 2 * c2 * s + 3 * c3 * s2 + 4 * c4 * s3 + 5 * c5 * s4)
            acc.append(2 * c2 + 6 * c3 * s + 12 * c4 * s2 + 20 * c5 * s3)
    return Point(tuple(pos), tuple(vel), tuple(acc), tuple(eff))


def trajectory_from_points(controller_joints: Sequence[str], joint_names: Sequence[str],
                           time_from_start_ns: Sequence[int],
                           positions: Sequence[Sequence[float]],
                           velocities: Sequence[Sequence[float]],
                           accelerations: Sequence[Sequence[float]],
                           effort: Sequence[Sequence[float]], start_ns: int = 0, *,
                           now_ns: int | None = None,
                           current_positions: Sequence[float] | None = None,
                           allow_partial_joints_goal: bool = False,
                           allow_nonzero_velocity_at_trajectory_end: bool = False
                           ) -> SampledTrajectory:
    """A JointTrajectory's points checked as the JTC's ``validate_trajectory_msg``
    (jazzy) does for an effort controller, then put in the controller's joint order.

    Args:
        controller_joints: the controller's joints (``joints``), in order (n).
        joint_names: the message's joint_names (J).
        time_from_start_ns: per point [ns] (M).
        positions, velocities, accelerations, effort: per point, J values each
            (velocities / accelerations / effort: J or none; a field is used only
            when every point carries it).
        start_ns: ``header.stamp`` [ns] (0 = at the first update).
        now_ns: the clock [ns]; a trajectory with a start that ends before it is
            refused (None: not checked).
        current_positions: the joints' current positions [m] (n), held by the
            joints a partial goal leaves out.
        allow_partial_joints_goal, allow_nonzero_velocity_at_trajectory_end: the
            JTC parameters of those names.

    Raises:
        ValueError: naming what is wrong (the JTC logs and drops such a trajectory).
    """
    ctrl, names = list(controller_joints), list(joint_names)
    _check_joints(ctrl, names, allow_partial_joints_goal)
    tfs = _check_times(time_from_start_ns, start_ns, now_ns)
    m, j = tfs.size, len(names)
    for i, q in enumerate(positions):
        if len(q) != j:
            raise ValueError(f'point {i} has {len(q)} positions for {j} joints '
                             '(allow_integration_in_goal_trajectories is not mirrored)')
    fields = {field: _optional_field(field, rows, m, j)
              for field, rows in (('velocities', velocities), ('accelerations', accelerations),
                                  ('effort', effort))}
    if not allow_nonzero_velocity_at_trajectory_end:
        for k, v in enumerate(velocities[-1]):
            if abs(v) > LAST_VELOCITY_TOLERANCE:
                raise ValueError(f'velocity of the last point of joint {names[k]!r} is not '
                                 f'0: {v!r} (allow_nonzero_velocity_at_trajectory_end is '
                                 'false)')
    pos = np.array(positions, dtype=float).reshape(m, j)
    if j != len(ctrl):
        pos, names = _fill_partial_goal(ctrl, names, pos, fields, current_positions)
    order = [names.index(x) for x in ctrl]   # sort_to_local_joint_order
    pos = pos[:, order]
    cols = {f: (None if a is None else a[:, order]) for f, a in fields.items()}
    return SampledTrajectory(tfs, pos, cols['velocities'], cols['accelerations'],
                             cols['effort'], start_ns=start_ns)


def _fill_partial_goal(ctrl: list[str], names: list[str], pos: np.ndarray,
                       fields: dict[str, np.ndarray | None],
                       current_positions: Sequence[float] | None
                       ) -> tuple[np.ndarray, list[str]]:
    """``fill_partial_goal``: the joints of ``ctrl`` a goal for ``names`` leaves out
    hold their current positions [m] (velocity, acceleration, effort 0); the positions
    (M, n) and the joint names with the missing ones appended (``fields`` extended in
    place).
    """
    if current_positions is None or len(current_positions) != len(ctrl):
        raise ValueError(f'a partial goal for {names} needs the current positions of '
                         f'{ctrl}')
    m = pos.shape[0]
    missing = [x for x in ctrl if x not in names]
    hold = np.array([[current_positions[ctrl.index(x)] for x in missing]])
    pos = np.hstack([pos, np.repeat(hold, m, axis=0)])
    for field, a in fields.items():
        if a is not None:
            fields[field] = np.hstack([a, np.zeros((m, len(missing)))])
    return pos, names + missing


def _check_joints(ctrl: list[str], names: list[str], allow_partial: bool) -> None:
    """The message's joint_names: the controller's (a subset with ``allow_partial``),
    none twice.
    """
    if not allow_partial and len(names) != len(ctrl):
        raise ValueError(f"joint_names {names} are not the controller's joints {ctrl} "
                         '(a subset needs allow_partial_joints_goal: true)')
    if not names:
        raise ValueError('empty joint_names')
    if len(set(names)) != len(names):
        raise ValueError(f'joint_names {names} name a joint twice')
    foreign = [x for x in names if x not in ctrl]
    if foreign:
        raise ValueError(f"joint_names {names}: {foreign} not among the controller's "
                         f'joints {ctrl}')


def _check_times(time_from_start_ns: Sequence[int], start_ns: int,
                 now_ns: int | None) -> np.ndarray:
    """time_from_start [ns] of the points: some, strictly increasing, not ending before
    ``now_ns`` (with a start).
    """
    if len(time_from_start_ns) == 0:
        raise ValueError('empty trajectory')
    tfs = np.asarray(time_from_start_ns, dtype=np.int64)
    if start_ns and now_ns is not None and start_ns + int(tfs[-1]) < now_ns:
        raise ValueError('trajectory ends in the past (header.stamp + last time_from_start)')
    back = np.flatnonzero(np.diff(tfs) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(f'time_from_start of points {i - 1} and {i} is not strictly '
                         f'increasing: {tfs[i - 1] / 1e9} s, {tfs[i] / 1e9} s')
    return tfs


def _optional_field(field: str, rows: Sequence[Sequence[float]], m: int,
                    j: int) -> np.ndarray | None:
    """An m × j array of a per-point field given at every point, else None (a point
    with another number of values than 0 or j: ValueError).
    """
    for i, q in enumerate(rows):
        if len(q) not in (0, j):
            raise ValueError(f'point {i} has {len(q)} {field} for {j} joints '
                             f'(expected 0 or {j})')
    return np.array(rows, dtype=float).reshape(m, j) if all(len(q) for q in rows) else None
