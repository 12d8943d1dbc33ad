"""Encode and decode whole-trial arrays in ``std_msgs/Float64MultiArray`` layouts.

Pure Python and numpy (no rclpy): the layout is described by ``(label, size,
stride)`` triples that the nodes copy into ``MultiArrayDimension``.

- feed-forward Δu_k: one dimension, label ``"trial=<k>"``, size N, stride N.
- trial data of trial k: ``dim[0]`` label ``"trial=<k>;signals=t,r,y,..."``,
  size S, stride S·N; ``dim[1]`` label ``"sample"``, size N, stride N; data is
  row-major S × N: the TRIAL_SIGNALS first, then any extra signals (an LFFC trial's
  ``u_lffc``, ``lffc_a_m``, ``lffc_b_m``, ``lffc_c_m``, ``lffc_d_m``).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

#: Signals of a trial, in their order in ``ilc/trial_data``.
TRIAL_SIGNALS: tuple[str, ...] = ('t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u')


class CodecError(ValueError):
    """A label or a data block does not match the documented layout."""


Dim = tuple[str, int, int]


def parse_label(label: str) -> dict[str, str]:
    """``"trial=3;signals=t,r"`` -> ``{'trial': '3', 'signals': 't,r'}``."""
    fields: dict[str, str] = {}
    for part in filter(None, label.split(';')):
        key, sep, value = part.partition('=')
        if not sep or not key:
            raise CodecError(f'malformed label field {part!r} in {label!r}')
        fields[key.strip()] = value.strip()
    return fields


def trial_index(label: str) -> int:
    """The trial index k in a label, or CodecError."""
    fields = parse_label(label)
    try:
        k = int(fields['trial'])
    except (KeyError, ValueError):
        raise CodecError(f'label {label!r} has no integer trial=<k> field') from None
    if k < 0:
        raise CodecError(f'negative trial index in label {label!r}')
    return k


def format_fields(fields: Mapping[str, object] | None) -> str:
    """``{'lost': 0, 'valid': 1}`` -> ``";lost=0;valid=1"`` (insertion order; '' when
    empty). Keys and values must not hold ``;`` or ``=``: CodecError."""
    if not fields:
        return ''
    parts = []
    for key, value in fields.items():
        key, value = str(key), str(value)
        if not key or any(c in key + value for c in ';=') or key in ('trial', 'signals'):
            raise CodecError(f'label field {key!r}={value!r}: the key may not be empty, '
                             "'trial' or 'signals', and neither may hold ; or =")
        parts.append(f'{key}={value}')
    return ';' + ';'.join(parts)


def encode_feedforward(k: int, delta_u: np.ndarray,
                       extra: Mapping[str, object] | None = None) -> tuple[list[Dim], np.ndarray]:
    """Layout and data of Δu_k [A]; ``extra`` key=value fields follow ``trial=<k>``
    in the label (e.g. the learner's ``learning=frozen``)."""
    data = np.ascontiguousarray(delta_u, dtype=np.float64).ravel()
    return [(f'trial={int(k)}{format_fields(extra)}', data.size, data.size)], data


def decode_feedforward(dims: Sequence[Dim], data: np.ndarray) -> tuple[int, np.ndarray]:
    """(k, Δu_k) from a feed-forward layout; CodecError when it is malformed."""
    if len(dims) != 1:
        raise CodecError(f'feed-forward needs 1 dimension, got {len(dims)}')
    label, size, _stride = dims[0]
    values = np.asarray(data, dtype=np.float64)
    if values.size != size:
        raise CodecError(f'feed-forward dim size {size} != data length {values.size}')
    return trial_index(label), values


def encode_trial(k: int, signals: Mapping[str, np.ndarray],
                 extra: Mapping[str, object] | None = None) -> tuple[list[Dim], np.ndarray]:
    """Layout and data of trial k; ``signals`` must hold every name in TRIAL_SIGNALS.

    Signals not in TRIAL_SIGNALS (e.g. an LFFC trial's ``u_lffc``, ``lffc_a_m``, ...)
    follow the standard ones, in the mapping's (insertion) order, so a producer that
    builds its mapping the same way always gets the same layout; their names must be
    non-empty and hold none of ``, ; =``. ``extra`` key=value fields follow
    ``signals=...`` in the dim[0] label (the controller's lockstep counters
    ``valid=1;lost=0;...``, see :mod:`ilc_motion_common.lockstep`, and ``lffc=1``)."""
    missing = [name for name in TRIAL_SIGNALS if name not in signals]
    if missing:
        raise CodecError(f'trial data lacks signals {missing}')
    names = list(TRIAL_SIGNALS)
    for name in signals:
        if name in TRIAL_SIGNALS:
            continue
        name = str(name)
        if not name or any(c in name for c in ',;='):
            raise CodecError(f'signal name {name!r} must be non-empty and hold none of , ; =')
        names.append(name)
    rows = [np.asarray(signals[name], dtype=np.float64).ravel() for name in names]
    n = rows[0].size
    if any(row.size != n for row in rows):
        raise CodecError('trial signals differ in length: '
                         + ', '.join(f'{s}={r.size}' for s, r in zip(names, rows)))
    s = len(rows)
    label = f'trial={int(k)};signals={",".join(names)}{format_fields(extra)}'
    return [(label, s, s * n), ('sample', n, n)], np.concatenate(rows)


def label_fields(dims: Sequence[Dim]) -> dict[str, str]:
    """Every key=value field of dim[0]'s label (trial data or feed-forward)."""
    if not dims:
        raise CodecError('layout has no dimensions')
    return parse_label(dims[0][0])


def decode_trial(dims: Sequence[Dim], data: np.ndarray) -> tuple[int, dict[str, np.ndarray]]:
    """(k, {signal: array}) from a trial-data layout; CodecError when malformed."""
    if len(dims) != 2:
        raise CodecError(f'trial data needs 2 dimensions, got {len(dims)}')
    (label, s, _), (_, n, _) = dims
    fields = parse_label(label)
    names = fields.get('signals', '').split(',')
    if len(names) != s:
        raise CodecError(f'label names {len(names)} signals but dim[0].size is {s}')
    values = np.asarray(data, dtype=np.float64)
    if values.size != s * n:
        raise CodecError(f'trial data has {values.size} values, layout needs {s}×{n}')
    block = values.reshape(s, n)
    return trial_index(label), {name: block[i] for i, name in enumerate(names)}
