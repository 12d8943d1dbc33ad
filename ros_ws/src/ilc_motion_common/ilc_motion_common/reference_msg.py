"""The reference trajectory as ``trajectory_msgs/JointTrajectory`` (topic ``reference``).

``joint_names`` n joints (default ``['slider']``); ``points[n]``: positions ``[r_0 ..
r_{n-1}]`` m, velocities ``[ṙ_j]`` m/s, accelerations ``[r̈_j]`` m/s² (one value per
joint, in ``joint_names`` order), ``time_from_start = n·dt`` (exact integer ns);
``header.frame_id``: the graph key's tag (:mod:`ilc_motion_common.graph_auth`) over dt
and every joint's r, ṙ, r̈ (float64, joint by joint: for one joint the bytes of
before several joints existed), '' without a key. In Python a reference is
:class:`ReferenceArrays`, arrays of shape (n_joints, N), also for one joint.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import chain
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .graph_auth import GraphKey
from .params import JOINT_NAMES_SPEC, joint_names_problems

#: The joint names a reference has unless told otherwise (``joint_names``' default).
DEFAULT_JOINT_NAMES: tuple[str, ...] = tuple(JOINT_NAMES_SPEC.default)  # type: ignore[arg-type]


class ReferenceMessageError(ValueError):
    """A reference message does not follow the contract."""


class ReferenceAuthError(ReferenceMessageError):
    """A reference whose graph-key tag is missing or wrong."""


@dataclass(frozen=True)
class ReferenceArrays:
    """A decoded reference: dt [s], and (n_joints, N) arrays r [m], ṙ [m/s], r̈ [m/s²]
    (row j = joint ``joint_names[j]``).
    """

    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    joint_names: tuple[str, ...] = DEFAULT_JOINT_NAMES

    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.position.shape[-1])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.position.shape[0])

    @property
    def dt_ns(self) -> int:
        """Sample time in integer nanoseconds (what the stamps use)."""
        return int(round(self.dt * 1e9))


def _tag(key: GraphKey, dt_ns: int, r: np.ndarray, rd: np.ndarray, rdd: np.ndarray) -> str:
    # C-order bytes of the (n_joints, N) arrays: joint 0's N values, then joint 1's, ...
    return key.reference_tag(dt_ns, (r.tobytes(), rd.tobytes(), rdd.tobytes()))


def _joint_rows(values, name: str) -> np.ndarray:
    arr = np.array(values, dtype=np.float64)          # a C-contiguous copy
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ReferenceMessageError(f'{name} must be (n_joints, N) (or N values for one '
                                    f'joint), got shape {arr.shape}')
    return arr


def _rows(values: list, n: int, nj: int) -> np.ndarray:
    """N per-point sequences of nj values -> (nj, N) C-contiguous float64."""
    flat = np.fromiter(chain.from_iterable(values), dtype=np.float64, count=n * nj)
    return np.ascontiguousarray(flat.reshape(n, nj).T)


def reference_to_msg(dt: float, position, velocity, acceleration,
                     key: GraphKey | None = None,
                     joint_names: Sequence[str] | None = None) -> JointTrajectory:
    """Build the reference message from dt [s] and (n_joints, N) arrays (m, m/s, m/s²;
    N values = one joint), tagged with ``key`` when given. ``joint_names``: n names
    (None: ``['slider']`` for one joint).
    """
    dt_ns = int(round(float(dt) * 1e9))
    if dt_ns <= 0:
        raise ReferenceMessageError(f'dt must be > 0, got {dt!r}')
    r = _joint_rows(position, 'position')
    rd = _joint_rows(velocity, 'velocity')
    rdd = _joint_rows(acceleration, 'acceleration')
    if not r.shape == rd.shape == rdd.shape or r.size == 0:
        raise ReferenceMessageError(
            f'position/velocity/acceleration shapes differ or are empty: {r.shape}, '
            f'{rd.shape}, {rdd.shape}')
    if joint_names is None:
        if r.shape[0] != 1:
            raise ReferenceMessageError(f'{r.shape[0]} joints need their joint_names')
        joint_names = DEFAULT_JOINT_NAMES
    names = [str(j) for j in joint_names]
    if len(names) != r.shape[0]:
        raise ReferenceMessageError(f'joint_names {names} for {r.shape[0]} joint(s) of '
                                    'position/velocity/acceleration')
    points = []
    for n, (p, v, a) in enumerate(zip(r.T.tolist(), rd.T.tolist(), rdd.T.tolist())):
        sec, nsec = divmod(n * dt_ns, 1_000_000_000)
        points.append(JointTrajectoryPoint(positions=p, velocities=v, accelerations=a,
                                           time_from_start=Duration(sec=sec, nanosec=nsec)))
    msg = JointTrajectory(joint_names=names, points=points)
    if key is not None:
        msg.header.frame_id = _tag(key, dt_ns, r, rd, rdd)
    return msg


def _points(msg: JointTrajectory) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray,
                                             np.ndarray]:
    """The message's own joint names, time_from_start [ns] and (nj, N) r, ṙ, r̈;
    ReferenceMessageError when it is not that shape (names, points of nj values each).
    """
    names = list(msg.joint_names)
    problems = joint_names_problems(names)
    if problems:
        raise ReferenceMessageError(f'reference {problems[0]}')
    nj = len(names)
    pts = msg.points
    n = len(pts)
    if n < 2:
        raise ReferenceMessageError(f'a reference needs at least 2 points, got {n}')
    tfs = np.empty(n, dtype=np.int64)
    for i, p in enumerate(pts):
        if len(p.positions) != nj or len(p.velocities) != nj or len(p.accelerations) != nj:
            what = ('1 position, 1 velocity and 1 acceleration' if nj == 1 else
                    f'{nj} positions, {nj} velocities and {nj} accelerations (one per joint '
                    f'of {names})')
            raise ReferenceMessageError(
                f'point {i}: needs exactly {what}, got '
                f'{len(p.positions)} / {len(p.velocities)} / {len(p.accelerations)} '
                '(mismatched position/velocity/acceleration lengths)')
        tfs[i] = p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
    r, rd, rdd = (_rows([getattr(p, field) for p in pts], n, nj)
                  for field in ('positions', 'velocities', 'accelerations'))
    return names, tfs, r, rd, rdd


def reference_from_msg(msg: JointTrajectory, key: GraphKey | None = None,
                       joint_names: Sequence[str] | None = DEFAULT_JOINT_NAMES
                       ) -> ReferenceArrays:
    """Decode and check a reference message: with ``key``, its tag first (a message that
    is not ours is refused as such, whatever it holds), then the expected
    ``joint_names`` in order (None: any distinct names), n values per field in every
    point, uniform time, finite values.

    Raises:
        ReferenceMessageError: naming both joint lists, or the first offending point.
        ReferenceAuthError: ``key`` given and the tag is missing or wrong (or the
            message is too malformed to carry one of ours).
    """
    try:
        names, tfs, r, rd, rdd = _points(msg)
    except ReferenceMessageError as exc:
        if key is None:
            raise
        raise ReferenceAuthError(f'not verifiable ({exc}): missing or wrong graph-key '
                                 'tag') from None
    n, nj = tfs.size, len(names)
    dt_ns = int(tfs[1] - tfs[0])
    if key is not None and not key.same(msg.header.frame_id, _tag(key, dt_ns, r, rd, rdd)):
        raise ReferenceAuthError(f'{n} points at dt {dt_ns / 1e9!r} s: missing or wrong '
                                 'graph-key tag')
    if joint_names is not None and names != list(joint_names):
        raise ReferenceMessageError(
            f'joint_names must be {list(joint_names)} (the joint_names of the node that '
            f'reads it, in order), got {names}')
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
    uneven = np.flatnonzero(steps != dt_ns)
    if uneven.size:
        i = int(uneven[0]) + 1
        raise ReferenceMessageError(
            f'time_from_start must be n·dt with a uniform dt = {dt_ns / 1e9!r} s; point {i} '
            f'is at {tfs[i] / 1e9!r} s, expected {i * dt_ns / 1e9!r} s')
    for name, values in (('position', r), ('velocity', rd), ('acceleration', rdd)):
        bad = np.argwhere(~np.isfinite(values))
        if bad.size:
            j, i = (int(x) for x in bad[np.argmin(bad[:, 1])])
            joint = '' if nj == 1 else f' (joint {names[j]!r})'
            raise ReferenceMessageError(
                f'reference holds non-finite values: {name} of point {i}{joint} is '
                f'{float(values[j, i])!r}')
    return ReferenceArrays(dt_ns / 1e9, r, rd, rdd, tuple(names))
