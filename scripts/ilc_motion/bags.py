"""Read an ilc-motion trial bag (rosbag2 directory, MCAP storage) without ROS.

Uses ``rosbags.highlevel.AnyReader`` with the schemas embedded in the bag (the
Jazzy typestore as a fallback), so analysis needs no running graph, no rclpy and
no project code beyond this module: everything is computed from the standard
messages in the bag.

- :func:`read_reference` -> r, ṙ, r̈ of the ``reference`` topic.
- :func:`read_states` -> t, y, v, F of ``slider/state`` (sorted by stamp, resent
  duplicates dropped).
- :func:`read_commands` -> t, i of ``slider/command``.
- :func:`read_trial_data` -> the ``ilc/trial_data`` signals of trial k.
- :func:`read_feedforward` -> {k: Δu_k} of ``ilc/feedforward``.
- :func:`error_from_bag` -> e = r − y, matching state stamps n·dt to reference samples.
"""
from __future__ import annotations

import re

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

__all__ = ['ReferenceData', 'StateData', 'CommandData', 'BagError', 'ErrorData',
           'topic_counts', 'read_reference', 'read_states', 'read_commands',
           'read_trial_data', 'read_feedforward', 'error_from_bag', 'trial_bags']

TRIAL_START = '/trial/start'
REFERENCE = '/reference'
SLIDER_STATE = '/slider/state'
SLIDER_COMMAND = '/slider/command'
TRIAL_DATA = '/ilc/trial_data'
FEEDFORWARD = '/ilc/feedforward'


class BagError(ValueError):
    """The bag lacks a topic or its messages break the interface contract."""


@dataclass(frozen=True)
class ReferenceData:
    """Reference of a trial: dt [s]; N-value arrays t [s], r [m], ṙ [m/s], r̈ [m/s²]."""

    dt: float
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @property
    def n(self) -> int:
        return int(self.position.size)


@dataclass(frozen=True)
class StateData:
    """Plant states by stamp: stamp_ns [ns], t [s], y [m], v [m/s], effort F [N],
    receive time [ns]; ``duplicates`` = messages dropped for a repeated stamp."""

    stamp_ns: np.ndarray
    t: np.ndarray
    y: np.ndarray
    v: np.ndarray
    effort: np.ndarray
    receive_ns: np.ndarray
    duplicates: int


@dataclass(frozen=True)
class CommandData:
    """Commands by stamp: stamp_ns [ns], t [s], motor current i [A], receive time [ns]."""

    stamp_ns: np.ndarray
    t: np.ndarray
    current: np.ndarray
    receive_ns: np.ndarray
    duplicates: int


@dataclass(frozen=True)
class ErrorData:
    """Tracking error over the N samples: n, t [s], r [m], y [m], e = r − y [m]."""

    n: np.ndarray
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    e: np.ndarray


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _messages(path: Path | str, topic: str) -> Iterator[tuple[int, Any]]:
    """(receive time [ns], deserialized message) of ``topic``, in bag order."""
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(path)], default_typestore=_typestore()) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, timestamp, raw in reader.messages(connections=connections):
            yield timestamp, reader.deserialize(raw, connection.msgtype)


def topic_counts(path: Path | str) -> dict[str, int]:
    """Messages per topic, from the bag's index."""
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(path)], default_typestore=_typestore()) as reader:
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return counts


def read_reference(path: Path | str) -> ReferenceData:
    """The last ``reference`` message of the bag.

    Raises:
        BagError: no reference, or a non-uniform ``time_from_start``.
    """
    last = None
    for _, msg in _messages(path, REFERENCE):
        last = msg
    if last is None:
        raise BagError(f'{path}: no {REFERENCE} message')
    pts = last.points
    if len(pts) < 2:
        raise BagError(f'{path}: reference has {len(pts)} points (needs >= 2)')
    r = np.array([p.positions[0] for p in pts], dtype=np.float64)
    rd = np.array([p.velocities[0] if len(p.velocities) else np.nan for p in pts])
    rdd = np.array([p.accelerations[0] if len(p.accelerations) else np.nan for p in pts])
    tfs = np.array([p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
                    for p in pts], dtype=np.int64)
    dt_ns = int(tfs[1] - tfs[0])
    if dt_ns <= 0 or not np.array_equal(tfs, tfs[0] + dt_ns * np.arange(tfs.size)):
        raise BagError(f'{path}: reference time_from_start is not uniform')
    return ReferenceData(dt_ns * 1e-9, tfs * 1e-9, r, rd, rdd)


def _stamped(path: Path | str, topic: str) -> tuple[np.ndarray, np.ndarray, list[Any], int]:
    """Messages of a stamped topic sorted by stamp, the first of each stamp kept."""
    seen: dict[int, tuple[int, Any]] = {}
    duplicates = 0
    for recv, msg in _messages(path, topic):
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if stamp in seen:
            duplicates += 1
            continue
        seen[stamp] = (recv, msg)
    stamps = np.array(sorted(seen), dtype=np.int64)
    recv = np.array([seen[s][0] for s in stamps.tolist()], dtype=np.int64)
    return stamps, recv, [seen[s][1] for s in stamps.tolist()], duplicates


def _first(values: Any) -> float:
    return float(values[0]) if len(values) else float('nan')


def read_states(path: Path | str) -> StateData:
    """``slider/state`` by stamp (y = position[0], v = velocity[0], F = effort[0])."""
    stamps, recv, msgs, dup = _stamped(path, SLIDER_STATE)
    if not msgs:
        raise BagError(f'{path}: no {SLIDER_STATE} message')
    return StateData(stamps, stamps * 1e-9,
                     np.array([_first(m.position) for m in msgs]),
                     np.array([_first(m.velocity) for m in msgs]),
                     np.array([_first(m.effort) for m in msgs]), recv, dup)


def read_commands(path: Path | str) -> CommandData:
    """``slider/command`` by stamp (i = effort[0] [A])."""
    stamps, recv, msgs, dup = _stamped(path, SLIDER_COMMAND)
    if not msgs:
        raise BagError(f'{path}: no {SLIDER_COMMAND} message')
    return CommandData(stamps, stamps * 1e-9,
                       np.array([_first(m.effort) for m in msgs]), recv, dup)


def _label_fields(label: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for part in filter(None, label.split(';')):
        key, _, value = part.partition('=')
        out[key.strip()] = value.strip()
    return out


def read_trial_data(path: Path | str, k: int | None = None) -> tuple[int, dict[str, np.ndarray]]:
    """Signals of ``ilc/trial_data`` (t, r, y, v, e, u_fb, u_ff, u; N values each).

    Args:
        k: the trial wanted; None = the last trial data in the bag.

    Raises:
        BagError: no (matching) trial data, or a malformed layout.
    """
    found = None
    for _, msg in _messages(path, TRIAL_DATA):
        dims = msg.layout.dim
        if len(dims) != 2:
            raise BagError(f'{path}: trial data with {len(dims)} dimensions')
        fields = _label_fields(dims[0].label)
        trial = int(fields['trial'])
        if k is None or trial == k:
            found = (trial, fields['signals'].split(','), int(dims[1].size),
                     np.asarray(msg.data, dtype=np.float64))
    if found is None:
        raise BagError(f'{path}: no {TRIAL_DATA} message' + (f' for trial {k}' if k else ''))
    trial, names, n, data = found
    if data.size != len(names) * n:
        raise BagError(f'{path}: trial data has {data.size} values, layout {len(names)}×{n}')
    block = data.reshape(len(names), n)
    return trial, {name: block[i].copy() for i, name in enumerate(names)}


def read_feedforward(path: Path | str) -> dict[int, np.ndarray]:
    """Every Δu_k [A] in the bag, by trial tag k (the last one per tag)."""
    out: dict[int, np.ndarray] = {}
    for _, msg in _messages(path, FEEDFORWARD):
        k = int(_label_fields(msg.layout.dim[0].label)['trial'])
        out[k] = np.asarray(msg.data, dtype=np.float64).copy()
    return out


def read_trial_start(path: Path | str) -> list[int]:
    """Trial indices published on ``trial/start`` during the bag."""
    return [int(msg.data[0]) for _, msg in _messages(path, TRIAL_START)]


def error_from_bag(path: Path | str) -> ErrorData:
    """e = r − y from the standard messages of a trial bag: state stamps n·dt
    are matched to reference sample n (n = 0 .. N−1; the end state N, which has no
    reference sample, is left out).

    Raises:
        BagError: a sample n < N has no state, or a stamp is not a multiple of dt.
    """
    ref = read_reference(path)
    states = read_states(path)
    dt_ns = int(round(ref.dt * 1e9))
    n = (states.stamp_ns + dt_ns // 2) // dt_ns
    if np.any(n * dt_ns != states.stamp_ns):
        bad = int(np.argmax(n * dt_ns != states.stamp_ns))
        raise BagError(f'{path}: state stamp {states.stamp_ns[bad]} ns is not n·dt')
    keep = (n >= 0) & (n < ref.n)
    n, y = n[keep], states.y[keep]
    if n.size != ref.n:
        missing = np.setdiff1d(np.arange(ref.n), n)
        raise BagError(f'{path}: {missing.size} of {ref.n} samples have no state '
                       f'(first missing n = {int(missing[0])})')
    r = ref.position[n]
    return ErrorData(n, ref.t[n], r, y, r - y)


_TRIAL_BAG = re.compile(r'trial_\d+')


def trial_bags(run_dir: Path | str) -> list[Path]:
    """The trial bags of a run folder (``<run>/bags/trial_NNNN``), in trial order.

    Bags of aborted trials (``trial_NNNN_aborted``, a trial the orchestrator ran
    again after a node died) are left out: see :func:`aborted_bags`."""
    return sorted(p for p in (Path(run_dir) / 'bags').glob('trial_*')
                  if p.is_dir() and _TRIAL_BAG.fullmatch(p.name))


def aborted_bags(run_dir: Path | str) -> list[Path]:
    """Bags of aborted trials of a run folder (``<run>/bags/trial_NNNN_aborted[_j]``)."""
    return sorted(p for p in (Path(run_dir) / 'bags').glob('trial_*_aborted*') if p.is_dir())
