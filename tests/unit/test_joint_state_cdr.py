"""joint_state_cdr: the hot path's JointState bytes are rclpy's JointState.

Content equality both ways against ``rclpy.serialization`` on random messages (the
bytes themselves differ only in padding: Fast-CDR leaves padding bytes and a tail
unset, this codec writes zeros), and a malformed message is refused, never a crash.
"""
from __future__ import annotations

import random

import pytest

from ilc_motion_common import joint_state_cdr as cdr


def _random_state(rng: random.Random):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec = rng.randint(-2**31, 2**31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, 2**32 - 1)
    msg.header.frame_id = ''.join(rng.choice('ab:07é') for _ in range(rng.randint(0, 40)))
    joints = rng.randint(0, 4)
    msg.name = [''.join(rng.choice('xyz_é') for _ in range(rng.randint(0, 12)))
                for _ in range(joints)]
    for field in ('position', 'velocity', 'effort'):  # empty, one per joint, or other
        count = rng.choice([0, joints, rng.randint(0, 10)])
        setattr(msg, field, [rng.uniform(-1e3, 1e3) for _ in range(count)])
    return msg


def _fields(msg) -> tuple:
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
            list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort))


def test_round_trips_against_rclpy() -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    rng = random.Random(20261216)
    for _ in range(2000):
        msg = _random_state(rng)
        fields = _fields(msg)
        decoded = cdr.decode(serialize_message(msg))      # rclpy's bytes, read here
        assert (decoded.sec, decoded.nanosec, decoded.frame_id, decoded.name,
                list(decoded.position), list(decoded.velocity),
                list(decoded.effort)) == fields
        ours = cdr.encode(*fields)                         # our bytes, read by rclpy
        assert _fields(deserialize_message(ours, JointState)) == fields


def test_one_joint_layout() -> None:
    """The lockstep sample: every byte, padding zero."""
    data = cdr.encode(3, 1_000_000, '7', ['slider'], [0.5], [0.25], [-1.0])
    assert data.hex() == (
        '00010000' '03000000' '40420f00'          # header, stamp 3 s + 1 ms
        '02000000' '3700' '0000'                  # frame_id "7" + NUL, pad to 4
        '01000000' '07000000' '736c6964657200'    # 1 name: "slider" + NUL
        '00' '01000000' '00000000' '000000000000e03f'   # pad, count 1, pad to 8, 0.5
        '01000000' '00000000' '000000000000d03f'        # 0.25
        '01000000' '00000000' '000000000000f0bf')       # -1.0


def test_malformed_messages_are_refused() -> None:
    from rclpy.serialization import serialize_message
    rng = random.Random(7)
    data = serialize_message(_random_state(rng))
    good = cdr.decode(data)
    for cut in range(len(data)):     # every truncation: refused or (tail padding) the same
        try:
            assert cdr.decode(data[:cut]) == good
        except cdr.JointStateCdrError:
            pass
    for _ in range(3000):            # random bytes flipped: refused or decoded, no crash
        mutated = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            mutated[rng.randrange(len(mutated))] = rng.randrange(256)
        try:
            cdr.decode(bytes(mutated))
        except cdr.JointStateCdrError:
            pass
    with pytest.raises(cdr.JointStateCdrError, match='little-endian'):
        cdr.decode(b'\x00\x00\x00\x00' + data[4:])      # big endian: not what rclpy sends
    with pytest.raises(cdr.JointStateCdrError, match='names cannot fit'):
        cdr.decode(cdr.encode(0, 0, '', [], [], [], [])[:-16]
                   + b'\xff\xff\xff\x7f' + b'\x00' * 12)
