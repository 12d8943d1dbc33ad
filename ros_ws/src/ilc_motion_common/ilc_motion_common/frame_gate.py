"""The first, cheapest test a keyed node puts a serialized steering message to (no rclpy):
does its ``header.frame_id`` have the shape the graph key's tag gives it
(:mod:`ilc_motion_common.graph_auth`)? Read straight from the CDR bytes, before any
deserialization, so a foreign flood of untagged messages costs a node a take and a
byte comparison per message, not a message object and its arrays.

Shapes (``TAG_HEX_CHARS`` lowercase hex digits make a tag):

- ``"<k>:<tag>"`` or ``"<k>.<a>:<tag>"`` (:data:`TRIAL_TAGGED`): trial start, trial data,
  feed-forward, command timing, states and commands;
- ``"<tag>"`` (:data:`BARE_TAG`): the reference.

Passing the gate proves nothing: the node still checks the tag itself (a forged one of
the right shape is refused there, at the cost of its deserialization and its tag).
Every message of the types gated here begins with a ``std_msgs/Header``: 4 bytes of
encapsulation, the stamp (8), then the frame_id as a CDR string (uint32 length with
the NUL, the characters, the NUL).
"""
from __future__ import annotations

import re
import struct

from .graph_auth import TAG_HEX_CHARS

__all__ = ['BARE_TAG', 'TRIAL_TAGGED', 'frame_id_of', 'tag_shaped']

_LENGTH = struct.Struct('<I')
_FRAME_OFFSET = 12        # encapsulation (4) + stamp (8)
_MAX_FRAME = 64           # longer than any tagged frame_id: not read further

#: ``"<k>:<tag>"`` / ``"<k>.<a>:<tag>"``
TRIAL_TAGGED = re.compile(rb'\d{1,10}(?:\.\d{1,10})?:[0-9a-f]{%d}' % TAG_HEX_CHARS)
#: ``"<tag>"`` (the reference)
BARE_TAG = re.compile(rb'[0-9a-f]{%d}' % TAG_HEX_CHARS)


def frame_id_of(data: bytes) -> bytes | None:
    """The ``header.frame_id`` of a serialized little-endian CDR message that begins with
    a Header (None when the bytes cannot hold one, or it is over 64 characters).
    """
    if len(data) < _FRAME_OFFSET + 5 or data[1] != 1:   # CDR_LE
        return None
    (length,) = _LENGTH.unpack_from(data, _FRAME_OFFSET)
    start = _FRAME_OFFSET + 4
    if not 1 <= length <= _MAX_FRAME + 1 or start + length > len(data):
        return None
    return bytes(data[start:start + length - 1])


def tag_shaped(data: bytes, shape: re.Pattern[bytes] = TRIAL_TAGGED) -> bool:
    """Whether the serialized message's frame_id has the tag's ``shape``."""
    frame_id = frame_id_of(data)
    return frame_id is not None and shape.fullmatch(frame_id) is not None
