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


def _accepts(check, data: bytes) -> bool:
    try:
        check(data)
    except cdr.JointStateCdrError:
        return False
    return True


def test_the_checker_accepts_exactly_what_decode_accepts() -> None:
    """JointStateChecker (the recorder's check of batched samples): on messages of the
    layouts it has learnt and on every kind of damage to them (flipped bytes in the
    structure, in frame_id, in the values; truncations), the same verdict as decode.
    """
    rng = random.Random(11)
    checker = cdr.JointStateChecker()
    fast = 0
    for _ in range(40):
        names = [''.join(rng.choice('xyz_é') for _ in range(rng.randint(1, 8)))
                 for _ in range(rng.randint(0, 3))]
        frame = ''.join(rng.choice('0123456789:ab') for _ in range(rng.randint(1, 20)))
        values = [[rng.uniform(-1, 1) for _ in names] for _ in range(3)]
        data = cdr.encode(rng.randint(0, 99), rng.randint(0, 10**9 - 1), frame, names, *values)
        checker.check(data)                                   # learns this layout
        for _ in range(150):
            mutated = bytearray(data)
            for _ in range(rng.randint(1, 3)):
                mutated[rng.randrange(len(mutated))] = rng.randrange(256)
            if rng.random() < 0.1:
                mutated = mutated[:rng.randrange(len(mutated))]
            sample = bytes(mutated)
            fast += len(sample) == len(data)
            assert _accepts(checker.check, sample) == _accepts(cdr.decode, sample), sample.hex()
    assert fast > 4000          # most went the fast way (same length as a learnt layout)
    # a non-UTF-8 frame_id of a known layout is refused on the fast path too
    good = cdr.encode(1, 2, 'abc', ['slider'], [0.1], [0.2], [0.3])
    checker.check(good)
    bad = good[:16] + b'\xff' + good[17:]
    with pytest.raises(cdr.JointStateCdrError, match='UTF-8'):
        checker.check(bad)


def test_the_checker_keeps_a_bounded_number_of_layouts() -> None:
    checker = cdr.JointStateChecker(max_layouts=4)
    for n in range(20):
        checker.check(cdr.encode(0, 0, 'x' * n, ['slider'], [0.0], [0.0], [0.0]))
        assert len(checker._layouts) <= 4
