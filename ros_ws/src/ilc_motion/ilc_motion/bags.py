"""Read an ilc-motion trial bag (rosbag2 directory, MCAP storage) without ROS.

Uses ``rosbags.rosbag2.Reader`` with the schemas embedded in the bag (the Jazzy
typestore as a fallback; as ``rosbags.highlevel.AnyReader`` does, but each distinct
set of schemas parsed once per process, :func:`bag_typestore`), so analysis needs no
running graph and no rclpy: everything is computed from the standard and
``ilc_interfaces`` messages in the bag (the typed ones decoded by the pure
:mod:`ilc_motion_common.array_codec`, topic names from :mod:`ilc_motion_common.topics`,
absolute as a bag stores them).

Each function takes a bag directory or a :class:`Bag` (:func:`open_bag`: the bag
read once, in one pass, each topic's messages in ``Reader.messages``' order by
:func:`ilc_motion.mcap_read.read_by_topic`). ``sensor_msgs/JointState`` topics are
decoded in bulk with numpy (messages of one layout at once; any other through the bag's
deserializer),
and a reference whose bytes were decoded before is taken from a small cache. Opening a
bag (:class:`Bag`, :func:`open_bag`, the typestore): :mod:`ilc_motion.bag_store`.

- :func:`read_reference` -> r, ṙ, r̈ of the ``reference`` topic.
- :func:`read_states` -> t, y, v, F of ``slider/state`` (sorted by stamp, resent
  duplicates dropped).
- :func:`read_commands` -> t, i of ``slider/command``.
- :func:`read_trial_data` -> the ``ilc/trial_data`` signals of trial k;
  :func:`read_trial` the whole trial (phase, dt, units, health).
- :func:`read_feedforward` -> {k: Δu_k} of ``ilc/feedforward``.
- :func:`read_command_timing` -> {k: CommandTiming} of ``slider/command_timing``
  (wall-clock trials).
- :func:`error_from_bag` -> e = r − y, matching state stamps n·dt to reference samples.
"""
from __future__ import annotations

import re

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilc_motion_common import joint_state_cdr
from ilc_motion_common import topics as _topics
from ilc_motion_common.array_codec import CodecError, Trial
from ilc_motion_common.array_codec import read_feedforward as _read_ff
from ilc_motion_common.array_codec import read_trial_data as _read_trial
from ilc_motion_common.array_codec import read_trial_start as _read_start
from ilc_motion_common.command_timing import CommandTiming, timing_from_msg

from .bag_store import (Bag, BagError, BagSource, bag_of, messages_of, open_bag,
                        topic_counts)

__all__ = ['Bag', 'open_bag', 'ReferenceData', 'StateData', 'CommandData', 'BagError', 'ErrorData',
           'topic_counts', 'read_reference', 'read_states', 'read_commands',
           'read_trial_data', 'read_trial', 'read_feedforward', 'read_command_timing',
           'error_from_bag',
           'trial_bags']


def bag_topic(name: str) -> str:
    """The topic as a bag of the default namespace stores it: ``'/' + name``."""
    return '/' + name.lstrip('/')


TRIAL_START = bag_topic(_topics.TRIAL_START)
REFERENCE = bag_topic(_topics.REFERENCE)
SLIDER_STATE = bag_topic(_topics.SLIDER_STATE)
SLIDER_COMMAND = bag_topic(_topics.SLIDER_COMMAND)
TRIAL_DATA = bag_topic(_topics.TRIAL_DATA)
FEEDFORWARD = bag_topic(_topics.FEEDFORWARD)
LFFC_PARAMETERS = bag_topic(_topics.LFFC_PARAMETERS)
LEARNER_STATUS = bag_topic(_topics.LEARNER_STATUS)
COMMAND_TIMING = bag_topic(_topics.COMMAND_TIMING)


@dataclass(frozen=True)
class ReferenceData:
    """Reference of a trial: dt [s]; t [s] (N values); r [m], ṙ [m/s], r̈ [m/s²] as
    (n_joints, N) arrays, joint by joint in ``joint_names`` order.
    """

    dt: float
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    joint_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Samples N."""
        return int(self.position.shape[-1])


@dataclass(frozen=True)
class StateData:
    """Plant states by stamp: stamp_ns [ns], t [s], receive time [ns] (M values);
    y [m], v [m/s], effort F [N] as (n_joints, M) arrays; ``duplicates`` = messages
    dropped for a repeated stamp; ``names`` = the first message's joint names.
    """

    stamp_ns: np.ndarray
    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    effort: np.ndarray
    receive_ns: np.ndarray
    duplicates: int
    names: tuple[str, ...] = ()


@dataclass(frozen=True)
class CommandData:
    """Commands by stamp: stamp_ns [ns], t [s], receive time [ns] (M values); motor
    current i [A] as an (n_joints, M) array; ``names`` = the first message's motors.
    """

    stamp_ns: np.ndarray
    t: np.ndarray
    current: np.ndarray
    receive_ns: np.ndarray
    duplicates: int
    names: tuple[str, ...] = ()


@dataclass(frozen=True)
class ErrorData:
    """Tracking error over the N samples: n, t [s] (N values); r [m], y [m],
    e = r − y [m] as (n_joints, N) arrays.
    """

    n: np.ndarray
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    e: np.ndarray


#: Decoded reference arrays by (type, serialized bytes): the recorder re-writes the same
#: latched reference into every trial bag, so a run's reference is decoded once.
_REFERENCE_CACHE: dict[tuple[str, bytes], tuple[Any, ...]] = {}
_REFERENCE_CACHE_SIZE = 4


def _reference_arrays(bag: Bag, data: bytes) -> tuple[Any, ...]:
    """r, ṙ, r̈ [m, m/s, m/s²] as (n_joints, N) arrays, time_from_start [ns] and the
    joint names of a serialized reference.

    Raises:
        BagError: a point's positions / velocities / accelerations are not one per
            joint (velocities and accelerations may be empty: NaN).
    """
    key = (bag.msgtypes[REFERENCE], data)
    cached = _REFERENCE_CACHE.get(key)
    if cached is None:
        msg = bag.deserialize(data, REFERENCE)
        names = tuple(str(j) for j in msg.joint_names)
        pts, n_joints = msg.points, len(names)

        def rows(field: str, optional: bool) -> np.ndarray:
            out = np.full((len(pts), n_joints), np.nan)
            for i, p in enumerate(pts):
                values = getattr(p, field)
                if len(values) == n_joints:
                    out[i] = values
                elif not (optional and len(values) == 0):
                    raise BagError(f'{bag.path}: reference point {i} has {len(values)} '
                                   f'{field} for {n_joints} joints {list(names)}')
            return np.ascontiguousarray(out.T)
        cached = (rows('positions', False), rows('velocities', True),
                  rows('accelerations', True),
                  np.array([p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
                            for p in pts], dtype=np.int64), names)
        if len(_REFERENCE_CACHE) >= _REFERENCE_CACHE_SIZE:
            _REFERENCE_CACHE.pop(next(iter(_REFERENCE_CACHE)))
        _REFERENCE_CACHE[key] = cached
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in cached)


def read_reference(source: BagSource) -> ReferenceData:
    """The last ``reference`` message of the bag.

    Raises:
        BagError: no reference, or a non-uniform ``time_from_start``.
    """
    bag = bag_of(source, REFERENCE)
    path = _bag_path(source)
    raws = bag.raw(REFERENCE)
    if not raws:
        raise BagError(f'{path}: no {REFERENCE} message')
    r, rd, rdd, tfs, names = _reference_arrays(bag, raws[-1][1])
    if tfs.size < 2 or not names:
        raise BagError(f'{path}: reference has {tfs.size} points of {len(names)} joints '
                       '(needs >= 2 points, >= 1 joint)')
    dt_ns = int(tfs[1] - tfs[0])
    if dt_ns <= 0 or not np.array_equal(tfs, tfs[0] + dt_ns * np.arange(tfs.size)):
        raise BagError(f'{path}: reference time_from_start is not uniform')
    return ReferenceData(dt_ns * 1e-9, tfs * 1e-9, r, rd, rdd, names)


# -- sensor_msgs/JointState, decoded in bulk (layout: ilc_motion_common.joint_state_cdr) ---------


def _decode_joint_states(bag: Bag, topic: str, raws: list[bytes]
                         ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Stamps [ns], values (M, 3, n_joints): position, velocity, effort per joint (NaN
    for an empty array), and the first message's names. Messages of one length and
    layout are decoded together with numpy; any other message with the bag's
    deserializer.

    Raises:
        BagError: a message's arrays are not one value per name of the first message.
    """
    if not raws:
        return np.empty(0, dtype=np.int64), np.empty((0, 3, 0)), ()
    first = bag.deserialize(raws[0], topic)
    names = tuple(str(n) for n in first.name)
    n_joints = len(names) or max(len(first.position), len(first.velocity), len(first.effort))
    out = np.empty((len(raws), 3, n_joints))
    stamps = np.empty(len(raws), dtype=np.int64)
    by_length: dict[int, list[int]] = {}
    for i, data in enumerate(raws):
        by_length.setdefault(len(data), []).append(i)
    slow: list[int] = []
    for length, rows in by_length.items():
        try:
            fixed, arrays = joint_state_cdr.layout(raws[rows[0]])
        except ValueError:
            slow += rows
            continue
        if any(count not in (0, n_joints) for count, _ in arrays):
            slow += rows  # the slow path names the message
            continue
        block = np.frombuffer(b''.join(raws[i] for i in rows), dtype=np.uint8).reshape(
            len(rows), length)
        same = np.all(block[:, fixed] == block[0, fixed], axis=1)
        idx = np.asarray(rows)[same]
        good = block[same]
        stamps[idx] = (good[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64) * 1_000_000_000
                       + good[:, 8:12].copy().view('<u4')[:, 0])
        for col, (count, offset) in enumerate(arrays):
            out[idx, col] = (good[:, offset:offset + 8 * n_joints].copy().view('<f8')
                             if count else np.nan)
        slow += np.asarray(rows)[~same].tolist()
    for i in slow:
        msg = bag.deserialize(raws[i], topic)
        stamps[i] = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        for col, values in enumerate((msg.position, msg.velocity, msg.effort)):
            if len(values) not in (0, n_joints):
                raise BagError(f'{bag.path}: {topic} message {i} has {len(values)} values '
                               f'for {n_joints} joints {list(names)}')
            out[i, col] = values if len(values) else np.nan
    return stamps, out, names


def _stamped(source: BagSource, topic: str
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, tuple[str, ...]]:
    """JointStates of a topic sorted by stamp, the first of each stamp kept: stamps [ns],
    receive times [ns], values (3, n_joints, M): position, velocity, effort; duplicates
    dropped; the joint names.
    """
    bag = bag_of(source, topic)
    raws = bag.raw(topic)
    stamps, values, names = _decode_joint_states(bag, topic, [data for _, data in raws])
    recv = np.array([ts for ts, _ in raws], dtype=np.int64)
    unique, first = np.unique(stamps, return_index=True)  # first occurrence of each stamp
    return (unique, recv[first], np.ascontiguousarray(values[first].transpose(1, 2, 0)),
            len(raws) - unique.size, names)


def read_states(source: BagSource) -> StateData:
    """``slider/state`` by stamp (y = position, v = velocity, F = effort; per joint)."""
    stamps, recv, values, dup, names = _stamped(source, SLIDER_STATE)
    if not stamps.size:
        raise BagError(f'{_bag_path(source)}: no {SLIDER_STATE} message')
    return StateData(stamps, stamps * 1e-9, values[0], values[1], values[2], recv, dup, names)


def read_commands(source: BagSource) -> CommandData:
    """``slider/command`` by stamp (i = effort [A], per motor)."""
    stamps, recv, values, dup, names = _stamped(source, SLIDER_COMMAND)
    if not stamps.size:
        raise BagError(f'{_bag_path(source)}: no {SLIDER_COMMAND} message')
    return CommandData(stamps, stamps * 1e-9, values[2], recv, dup, names)


def _bag_path(source: BagSource) -> Path | str:
    return source.path if isinstance(source, Bag) else source


def read_trial(source: BagSource, k: int | None = None) -> Trial:
    """The ``ilc/trial_data`` of trial k (None = the last in the bag): phase, dt [s],
    signals by name (t (N,), r, y, v, e, u_fb, u_ff, u, ... (n_joints, N) each), units,
    health, joint names.

    Raises:
        BagError: no (matching) trial data, or a malformed message.
    """
    path = _bag_path(source)
    found = None
    for _, msg in messages_of(source, TRIAL_DATA):
        if k is None or int(msg.trial) == k:
            found = msg
    if found is None:
        raise BagError(f'{path}: no {TRIAL_DATA} message' + (f' for trial {k}' if k else ''))
    try:
        trial = _read_trial(found)
    except CodecError as exc:
        raise BagError(f'{path}: trial data: {exc}') from None
    trial.signals = {name: values.copy() for name, values in trial.signals.items()}
    return trial


def read_trial_data(source: BagSource, k: int | None = None) -> tuple[int, dict[str, np.ndarray]]:
    """(k, signals) of ``ilc/trial_data`` (see :func:`read_trial`), the signals of the
    first joint as 1-D (N,) arrays.
    """
    trial = read_trial(source, k)
    return trial.trial, trial.joint_signals(trial.joint_names[0])


def read_feedforward(source: BagSource) -> dict[int, np.ndarray]:
    """Every Δu_k [A] in the bag, by trial k (the last one per trial), (n_joints, N)."""
    out: dict[int, np.ndarray] = {}
    for _, msg in messages_of(source, FEEDFORWARD):
        try:
            ff = _read_ff(msg)
        except CodecError as exc:
            raise BagError(f'{_bag_path(source)}: feed-forward: {exc}') from None
        out[ff.trial] = np.array(ff.values, dtype=np.float64)
    return out


def read_command_timing(source: BagSource) -> dict[int, CommandTiming]:
    """The final command timing of every wall-clock trial in the bag, by trial k
    (announcements left out; empty for a lockstep bag).
    """
    out: dict[int, CommandTiming] = {}
    for _, msg in messages_of(source, COMMAND_TIMING):
        if msg.complete:
            out[int(msg.trial)] = timing_from_msg(msg)
    return out


def read_trial_start(source: BagSource) -> list[int]:
    """Trial indices published on ``trial/start`` during the bag."""
    return [_read_start(msg, None).trial for _, msg in messages_of(source, TRIAL_START)]


def error_from_bag(source: BagSource) -> ErrorData:
    """E = r − y from the standard messages of a trial bag: state stamps n·dt
    are matched to reference sample n (n = 0 .. N−1; the end state N, which has no
    reference sample, is left out).

    Raises:
        BagError: a sample n < N has no state, or a stamp is not a multiple of dt.
    """
    bag = bag_of(source, REFERENCE, SLIDER_STATE)
    path = _bag_path(source)
    ref = read_reference(bag)
    states = read_states(bag)
    dt_ns = int(round(ref.dt * 1e9))
    n = (states.stamp_ns + dt_ns // 2) // dt_ns
    if np.any(n * dt_ns != states.stamp_ns):
        bad = int(np.argmax(n * dt_ns != states.stamp_ns))
        raise BagError(f'{path}: state stamp {states.stamp_ns[bad]} ns is not n·dt')
    keep = (n >= 0) & (n < ref.n)
    n, y = n[keep], states.y[:, keep]
    if n.size != ref.n:
        missing = np.setdiff1d(np.arange(ref.n), n)
        raise BagError(f'{path}: {missing.size} of {ref.n} samples have no state '
                       f'(first missing n = {int(missing[0])})')
    if states.names and ref.joint_names and states.names != ref.joint_names:
        raise BagError(f'{path}: state joints {list(states.names)} are not the '
                       f"reference's {list(ref.joint_names)}")
    r = ref.position[:, n]
    return ErrorData(n, ref.t[n], r, y, r - y)


_TRIAL_BAG = re.compile(r'trial_\d+')


def trial_bags(run_dir: Path | str) -> list[Path]:
    """The trial bags of a run folder (``<run>/bags/trial_NNNN``), in trial order.

    Bags of aborted trials (``trial_NNNN_aborted``, a trial the orchestrator ran
    again after a node died) are left out: see :func:`aborted_bags`.
    """
    return sorted(p for p in (Path(run_dir) / 'bags').glob('trial_*')
                  if p.is_dir() and _TRIAL_BAG.fullmatch(p.name))


def aborted_bags(run_dir: Path | str) -> list[Path]:
    """Bags of aborted trials of a run folder (``<run>/bags/trial_NNNN_aborted[_j]``)."""
    return sorted(p for p in (Path(run_dir) / 'bags').glob('trial_*_aborted*') if p.is_dir())
