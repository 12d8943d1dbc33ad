"""Pieces the protocol's codecs share: the bytes the graph key's tag covers for each
message (:mod:`.graph_auth`), the tagged ``frame_id`` and its check, and the checks of
joint names and per-joint arrays.
"""
from __future__ import annotations

import struct
from typing import Any, Sequence

import numpy as np

from .graph_auth import GraphKey, sample_frame_id, sample_tag, sample_trial
from .topics import SLIDER_JOINT

from .protocol_values import CodecError

# -- digests (what the tag covers) -----------------------------------------------------------


def _text(value: str) -> bytes:
    raw = value.encode()
    return struct.pack('<I', len(raw)) + raw


def _f64(values: Any) -> bytes:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float64)).tobytes()


def _start_parts(trial: int, seq: int, samples: int, phase: int) -> tuple[bytes, ...]:
    return (struct.pack('<IIIB', trial, seq, samples, phase),)


def _trial_parts(msg: Any) -> tuple[bytes, ...]:
    h = msg.health
    parts = [struct.pack('<IBdI', int(msg.trial), int(msg.phase), float(msg.dt_s),
                         int(msg.samples)),
             struct.pack('<?IIII', bool(h.valid), int(h.lost), int(h.duplicates),
                         int(h.stale), int(h.bad))]
    parts += [_text(j) for j in msg.joint_names]
    for s in msg.signals:
        parts += [_text(s.name), _text(s.joint), _text(s.unit), _f64(s.values)]
    return tuple(parts)


def _ff_parts(msg: Any) -> tuple[bytes, ...]:
    parts = [struct.pack('<IIBi', int(msg.trial), int(msg.samples), int(msg.learning_state),
                         int(msg.best_trial)), _text(msg.unit), _text(msg.law)]
    parts += [_text(j) for j in msg.joint_names]
    parts.append(_f64(msg.values))
    return tuple(parts)


def _timing_parts(msg: Any) -> tuple[bytes, ...]:
    return (struct.pack('<I?dIIIIIdddd', int(msg.trial), bool(msg.complete), float(msg.dt_s),
                        int(msg.samples), int(msg.commands_on_time), int(msg.commands_late),
                        int(msg.commands_missing), int(msg.commands_duplicate),
                        float(msg.latency_p50_s), float(msg.latency_p99_s),
                        float(msg.latency_max_s), float(msg.wake_late_max_s)),)


def _frame_id(trial: int, key: GraphKey | None, kind: bytes, parts: Sequence[bytes]) -> str:
    return sample_frame_id(trial, None if key is None else key.tag(kind, *parts))


def _authentic(msg: Any, key: GraphKey | None, kind: bytes, parts: Sequence[bytes]) -> bool:
    """True without a key; with one, the frame_id names the message's trial and holds
    the right tag.
    """
    if key is None:
        return True
    frame_id = msg.header.frame_id
    return (sample_trial(frame_id) == int(msg.trial)
            and key.same(sample_tag(frame_id), key.tag(kind, *parts)))


def _joint_list(joint_names: Sequence[str] | None) -> list[str]:
    """The joint names of a message to build (default: the one slider); CodecError
    for an empty list, an empty or a repeated name.
    """
    names = [SLIDER_JOINT] if joint_names is None else [str(j) for j in joint_names]
    _check_joint_names(names)
    return names


def _check_joint_names(names: Sequence[str]) -> None:
    if not names:
        raise CodecError('no joint names')
    if any(not j for j in names):
        raise CodecError(f'joint_names {list(names)} holds an empty name')
    if len(set(names)) != len(names):
        raise CodecError(f'joint_names {list(names)} names a joint twice')


def _per_joint(name: str, values: Any, n_joints: int) -> np.ndarray:
    """``values`` as an (n_joints, N) float64 array (1-D accepted for one joint)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and n_joints == 1:
        return arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[0] != n_joints:
        raise CodecError(f'{name} has shape {arr.shape}, expected ({n_joints}, N): one row '
                         'per joint')
    return arr


def _floats(values: Any) -> np.ndarray:
    """A ``float64[]`` field as a float64 array (a view of an rclpy array.array)."""
    return np.frombuffer(values, dtype=np.float64) if hasattr(values, 'typecode') \
        else np.asarray(values, dtype=np.float64)
