"""The reference trajectory as ``trajectory_msgs/JointTrajectory`` (topic ``reference``).

``joint_names = ['slider']``; ``points[n]``: positions ``[r]`` m, velocities ``[ṙ]``
m/s, accelerations ``[r̈]`` m/s², ``time_from_start = n·dt`` (exact integer ns);
``header.frame_id``: the graph key's tag (:mod:`ilc_motion_common.graph_auth`), ''
without a key.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from . import topics
from .graph_auth import GraphKey


class ReferenceMessageError(ValueError):
    """A reference message does not follow the contract."""


class ReferenceAuthError(ReferenceMessageError):
    """A reference whose graph-key tag is missing or wrong."""


@dataclass(frozen=True)
class ReferenceArrays:
    """A decoded reference: dt [s], and N-value arrays r [m], ṙ [m/s], r̈ [m/s²]."""

    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @property
    def n(self) -> int:
        return int(self.position.size)

    @property
    def dt_ns(self) -> int:
        """Sample time in integer nanoseconds (what the stamps use)."""
        return int(round(self.dt * 1e9))


def _tag(key: GraphKey, dt_ns: int, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray) -> str:
    return key.reference_tag(dt_ns, (r.tobytes(), rd.tobytes(), rdd.tobytes()))


def reference_to_msg(dt: float, position, velocity, acceleration,
                     key: GraphKey | None = None) -> JointTrajectory:
    """Build the reference message from dt [s] and N-value arrays (m, m/s, m/s²),
    tagged with ``key`` when given.
    """
    dt_ns = int(round(float(dt) * 1e9))
    if dt_ns <= 0:
        raise ReferenceMessageError(f'dt must be > 0, got {dt!r}')
    r = np.asarray(position, dtype=np.float64).ravel()
    rd = np.asarray(velocity, dtype=np.float64).ravel()
    rdd = np.asarray(acceleration, dtype=np.float64).ravel()
    if not r.size == rd.size == rdd.size or r.size == 0:
        raise ReferenceMessageError(
            f'position/velocity/acceleration lengths differ or are 0: {r.size}, {rd.size}, '
            f'{rdd.size}')
    points = []
    for n, (p, v, a) in enumerate(zip(r.tolist(), rd.tolist(), rdd.tolist())):
        sec, nsec = divmod(n * dt_ns, 1_000_000_000)
        points.append(JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a],
                                           time_from_start=Duration(sec=sec, nanosec=nsec)))
    msg = JointTrajectory(joint_names=[topics.SLIDER_JOINT], points=points)
    if key is not None:
        msg.header.frame_id = _tag(key, dt_ns, r, rd, rdd)
    return msg


def reference_from_msg(msg: JointTrajectory, key: GraphKey | None = None) -> ReferenceArrays:
    """Decode and check a reference message (one joint, uniform time, all fields;
    with ``key``, its tag).

    Raises:
        ReferenceMessageError: with the first offending point.
        ReferenceAuthError: ``key`` given and the tag is missing or wrong.
    """
    if list(msg.joint_names) != [topics.SLIDER_JOINT]:
        raise ReferenceMessageError(
            f'joint_names must be [{topics.SLIDER_JOINT!r}], got {list(msg.joint_names)}')
    pts = msg.points
    n = len(pts)
    if n < 2:
        raise ReferenceMessageError(f'a reference needs at least 2 points, got {n}')
    r = np.empty(n)
    rd = np.empty(n)
    rdd = np.empty(n)
    tfs = np.empty(n, dtype=np.int64)
    for i, p in enumerate(pts):
        if len(p.positions) != 1 or len(p.velocities) != 1 or len(p.accelerations) != 1:
            raise ReferenceMessageError(
                f'point {i}: needs exactly 1 position, 1 velocity and 1 acceleration, got '
                f'{len(p.positions)} / {len(p.velocities)} / {len(p.accelerations)} '
                '(mismatched position/velocity/acceleration lengths)')
        r[i] = p.positions[0]
        rd[i] = p.velocities[0]
        rdd[i] = p.accelerations[0]
        tfs[i] = p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
    if tfs[0] != 0:
        raise ReferenceMessageError(
            f'time_from_start of point 0 must be 0, got {tfs[0] / 1e9!r} s')
    steps = np.diff(tfs)
    back = np.flatnonzero(steps <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ReferenceMessageError(
            f'time_from_start is not increasing at point {i} ({tfs[i - 1] / 1e9!r} s -> '
            f'{tfs[i] / 1e9!r} s)')
    dt_ns = int(steps[0])
    uneven = np.flatnonzero(steps != dt_ns)
    if uneven.size:
        i = int(uneven[0]) + 1
        raise ReferenceMessageError(
            f'time_from_start must be n·dt with a uniform dt = {dt_ns / 1e9!r} s; point {i} '
            f'is at {tfs[i] / 1e9!r} s, expected {i * dt_ns / 1e9!r} s')
    for name, values in (('position', r), ('velocity', rd), ('acceleration', rdd)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ReferenceMessageError(
                f'reference holds non-finite values: {name} of point {int(bad[0])} is '
                f'{float(values[bad[0]])!r}')
    if key is not None and not key.same(msg.header.frame_id, _tag(key, dt_ns, r, rd, rdd)):
        raise ReferenceAuthError(f'{n} points at dt {dt_ns / 1e9!r} s: missing or wrong '
                                 'graph-key tag')
    return ReferenceArrays(dt_ns / 1e9, r, rd, rdd)
