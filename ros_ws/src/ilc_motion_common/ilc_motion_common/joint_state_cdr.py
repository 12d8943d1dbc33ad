"""``sensor_msgs/msg/JointState`` as CDR bytes, for the lockstep hot path.

slider_sim and pd_controller exchange one JointState per sample and direction. rclpy
turns every message received into Python objects (``JointState``, ``Header``,
``Time``, three ``array('d')``) and every message sent back into C: several times
the codec's cost per one-joint JointState, about a third of a composed lockstep step
(the figures: the commit that added this module). The two nodes instead take
the serialized message (``raw=True`` subscription) and publish bytes built here,
about 2 µs each way.

The bytes are those rclpy (rmw_fastrtps, Fast-CDR) writes for the same message, byte
for byte (ros_ws/src/ilc_motion_common/test/test_joint_state_cdr.py compares them with
``rclpy.serialization.serialize_message`` and decodes its output): little-endian CDR
with the 4-byte encapsulation header ``00 01 00 00``; alignment counts from the end
of that header; ``stamp`` int32 sec + uint32 nanosec; a string is its uint32 length
(with the NUL) then its UTF-8 bytes and the NUL; a sequence is its uint32 count, then
its elements (float64 aligned to 8 only when there is at least one: Fast-CDR writes
no padding before an empty sequence's elements). Other tools see ordinary
JointState messages on the same topics.

:func:`decode` refuses what is not a whole, well-formed JointState
(:class:`JointStateCdrError`), so a foreign message cannot crash a node;
:class:`JointStateChecker` tells the same for many messages of one layout, faster.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

__all__ = ['JointStateCdrError', 'JointStateSample', 'JointStateShape', 'STAMP', 'STAMP_OFFSET',
           'encode', 'decode', 'layout', 'JointStateChecker']

_HEADER = b'\x00\x01\x00\x00'   # CDR little endian, no options
_U32 = struct.Struct('<I')
#: ``header.stamp`` (int32 sec, uint32 nanosec), at byte :data:`STAMP_OFFSET` of the
#: message (after the 4-byte encapsulation header) of any stamped message.
STAMP = struct.Struct('<iI')
_STAMP_LENGTH = struct.Struct('<iII')   # stamp, then frame_id's length
_ENCAPSULATION = len(_HEADER)
STAMP_OFFSET = _ENCAPSULATION


class JointStateCdrError(ValueError):
    """The bytes are not a whole little-endian CDR ``sensor_msgs/msg/JointState``."""


class JointStateSample(NamedTuple):
    """A decoded JointState: stamp (sec, nanosec), ``header.frame_id``, names and the
    position [m], velocity [m/s] and effort [N or A] values (as sent: any lengths).
    """

    sec: int
    nanosec: int
    frame_id: str
    name: list[str]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


_PAD = (b'', b'\x00', b'\x00\x00', b'\x00\x00\x00', b'\x00' * 4, b'\x00' * 5, b'\x00' * 6,
        b'\x00' * 7)
_DOUBLES = [struct.Struct(f'<{n}d') for n in range(9)]   # 0..8 values: precompiled


def _doubles_struct(n: int) -> struct.Struct:
    return _DOUBLES[n] if n < len(_DOUBLES) else struct.Struct(f'<{n}d')


def encode(sec: int, nanosec: int, frame_id: str, name: Sequence[str],
           position: Sequence[float], velocity: Sequence[float],
           effort: Sequence[float]) -> bytes:
    """The CDR bytes of a JointState with this stamp, frame_id and values (decoded
    by rclpy as the same message; padding bytes are zero).
    """
    u32 = _U32.pack
    text = frame_id.encode()
    parts = [_HEADER, STAMP.pack(sec, nanosec), u32(len(text) + 1), text, b'\x00']
    off = 13 + len(text)           # offset after the encapsulation header
    pad = -off % 4
    parts += (_PAD[pad], u32(len(name)))
    off += pad + 4
    for item in name:
        text = item.encode()
        pad = -off % 4
        parts += (_PAD[pad], u32(len(text) + 1), text, b'\x00')
        off += pad + 5 + len(text)
    for values in (position, velocity, effort):
        n = len(values)
        pad = -off % 4
        parts += (_PAD[pad], u32(n))
        off += pad + 4
        if n:
            pad = -off % 8
            parts += (_PAD[pad], _doubles_struct(n).pack(*values))
            off += pad + 8 * n
    return b''.join(parts)


def decode(data: bytes) -> JointStateSample:
    """The fields of a serialized JointState (``raw=True`` subscription bytes).

    One flat pass (this runs twice per lockstep sample): ``p`` is the absolute byte
    offset; 4-alignment from the end of the 4-byte header is ``-p % 4``, 8-alignment
    ``(4 - p) % 8``.

    Raises:
        JointStateCdrError: truncated, not CDR little endian, a count past the end, a
            string without its NUL or not UTF-8.
    """
    if data[:2] != _HEADER[:2]:
        raise JointStateCdrError(f'not a little-endian CDR message (header '
                                 f'{bytes(data[:4]).hex()})')
    size = len(data)
    u32 = _U32.unpack_from
    try:
        sec, nanosec, length = _STAMP_LENGTH.unpack_from(data, _ENCAPSULATION)
        p = _ENCAPSULATION + 12
        end = p + length - 1                       # the string's NUL
        if length == 0 or end >= size or data[end]:
            raise JointStateCdrError(f'bad frame_id (length {length})')
        frame_id = data[p:end].decode()
        p = end + 1
        p += -p % 4
        (count,) = u32(data, p)
        p += 4
        if count * 5 > size:   # a name takes 5 bytes at least: refuse before looping
            raise JointStateCdrError(f'{count} names cannot fit in {size} bytes')
        names = []
        for _ in range(count):
            p += -p % 4
            (length,) = u32(data, p)
            p += 4
            end = p + length - 1
            if length == 0 or end >= size or data[end]:
                raise JointStateCdrError(f'bad name (length {length}) at byte {p - 4}')
            names.append(data[p:end].decode())
            p = end + 1
        arrays: list[Sequence[object]] = [names]
        for _ in range(3):                         # position, velocity, effort
            p += -p % 4
            (n,) = u32(data, p)
            p += 4
            if n:
                p += (4 - p) % 8
                if p + 8 * n > size:
                    raise JointStateCdrError(f'{n} float64 values do not fit in {size} bytes')
                arrays.append(_doubles_struct(n).unpack_from(data, p))
                p += 8 * n
            else:
                arrays.append(())
    except struct.error as exc:          # a field past the end
        raise JointStateCdrError(f'truncated JointState ({size} bytes): {exc}') from None
    except UnicodeDecodeError as exc:
        raise JointStateCdrError(f'a string is not UTF-8: {exc}') from None
    return JointStateSample._make((sec, nanosec, frame_id, *arrays))


def layout(data: bytes) -> tuple[list[int], list[tuple[int, int]]]:
    """Where a little-endian CDR JointState keeps its values, for decoding many
    messages of one layout at once (``ilc_motion.bags`` reads a bag's states with numpy).

    Returns:
        the byte offsets that fix the layout (encapsulation header, every string length
        and sequence count), and (count, byte offset of the first float64) of position,
        velocity and effort. Offsets count from the start of ``data``.
    Raises:
        JointStateCdrError: not little-endian CDR, or shorter than its counts say.
    """
    if data[:2] != _HEADER[:2]:
        raise JointStateCdrError('not little-endian CDR')
    size = len(data) - _ENCAPSULATION
    fixed = [0, 1]
    o = 8  # after header.stamp (int32 sec, uint32 nanosec), relative to byte 4

    def u32() -> int:
        nonlocal o
        o += -o % 4
        if o + 4 > size:
            raise JointStateCdrError('truncated')
        fixed.extend(range(4 + o, 8 + o))
        value = int.from_bytes(data[4 + o:8 + o], 'little')
        o += 4
        return value

    skip = u32()  # header.frame_id (its length includes the NUL)
    o += skip
    for _ in range(u32()):  # name[]
        skip = u32()
        o += skip
    arrays = []
    for _ in range(3):  # position[], velocity[], effort[]
        count = u32()
        if count:
            o += -o % 8
        arrays.append((count, 4 + o))
        o += 8 * count
    if o > size:
        raise JointStateCdrError('truncated')
    return fixed, arrays


class JointStateShape(NamedTuple):
    """Where a whole JointState keeps frame_id and its values (byte offsets into the
    message, see :meth:`JointStateChecker.check`).

    Attributes:
        frame_start, frame_end: ``header.frame_id``'s characters are
            ``data[frame_start:frame_end]``.
        arrays: (count, byte offset of the first float64) of position, velocity and
            effort; a field's little-endian float64 bytes are
            ``data[offset:offset + 8 * count]``.
    """

    frame_start: int
    frame_end: int
    arrays: tuple[tuple[int, int], ...]


def _skeleton(data: bytes) -> tuple[tuple[tuple[int, int], ...], JointStateShape]:
    """Where a JointState that :func:`decode` accepts keeps its structure bytes.

    Returns:
        the (start, end) byte ranges of everything but the stamp, frame_id's characters
        and the float64 values (encapsulation header, frame_id's length and NUL, the
        names: count, lengths, characters, NULs and the padding between them, and the
        three sequence counts: :func:`layout`'s last 12 fixed bytes), and its shape.
    """
    fixed, arrays = layout(data)
    counts = fixed[-12::4]                         # first byte of each sequence count
    (length,) = _U32.unpack_from(data, _ENCAPSULATION + 8)
    start = _ENCAPSULATION + 12
    end = start + length - 1                       # frame_id's NUL
    ranges = ((0, 2), (start - 4, start), (end, counts[0] + 4),
              (counts[1], counts[1] + 4), (counts[2], counts[2] + 4))
    return ranges, JointStateShape(start, end, tuple(arrays))


class JointStateChecker:
    """Tells whether bytes are a whole JointState, as :func:`decode` does, but ~4× faster
    for messages laid out like one already checked (a stream of one node's samples).

    A message of the same byte length whose structure bytes (:func:`_skeleton`: the
    encapsulation header, every length and count, the names, frame_id's NUL) equal
    those of a message that decoded is laid out the same way, so it decodes too when
    its frame_id's characters are UTF-8: that is all :meth:`check` verifies then.
    Anything else is decoded in full. At most ``max_layouts`` layouts are kept (a
    flood of odd sizes cannot grow it).
    """

    def __init__(self, max_layouts: int = 64) -> None:
        self._max = max_layouts
        self._layouts: dict[int, tuple[tuple[tuple[int, int], ...], tuple[bytes, ...],
                                       JointStateShape]] = {}

    def check(self, data: bytes) -> JointStateShape:
        """Return where ``data`` keeps frame_id and its values if it is a whole
        JointState, else raise.

        Raises:
            JointStateCdrError: as :func:`decode` would.
        """
        known = self._layouts.get(len(data))
        if known is not None:
            ranges, expected, shape = known
            if tuple([data[a:b] for a, b in ranges]) == expected:
                try:
                    data[shape.frame_start:shape.frame_end].decode()
                except UnicodeDecodeError as exc:
                    raise JointStateCdrError(f'a string is not UTF-8: {exc}') from None
                return shape
        decode(data)
        if len(self._layouts) >= self._max:
            self._layouts.clear()
        ranges, shape = _skeleton(data)
        self._layouts[len(data)] = (ranges, tuple([data[a:b] for a, b in ranges]), shape)
        return shape
