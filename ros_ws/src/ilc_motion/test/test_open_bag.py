"""The recorder's bag bookkeeping (ilc_motion.bag_writer.OpenBag.write_many): samples of
another trial kept out, duplicate stamps counted, counts and times, what the bag holds.
"""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from ilc_motion.bag_writer import OpenBag
from ilc_motion.recorder_topics import DEFAULT_TOPICS

STATE, COMMAND, REFERENCE = '/slider/state', '/slider/command', '/reference'


def _joint_state(n: int, frame_id: str) -> bytes:
    msg = JointState(name=['slider'], position=[0.001 * n], velocity=[0.0], effort=[0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * 1_000_000, 1_000_000_000)
    msg.header.frame_id = frame_id
    return serialize_message(msg)


def _open(path: Path, trial: int | None) -> OpenBag:
    return OpenBag(path, [(spec, '/' + spec.name) for spec in DEFAULT_TOPICS], trial)


def test_samples_naming_another_trial_are_kept_out_and_counted(tmp_path: Path) -> None:
    kept, messages = [], []
    for n in range(300):
        # trial 3's own samples, with and without a tag; others name trial 2, 30, none
        frame = ['3', '3:retry', '2', '2:3', '30', '', 'x'][n % 7]
        data = _joint_state(n, frame)
        messages.append((1_000 + n, STATE if n % 2 else COMMAND, data))
        if frame not in ('2', '2:3', '30'):
            kept.append(messages[-1])
    messages.append((5_000, STATE, messages[1][2]))    # state 1 again: a duplicate stamp
    kept.append(messages[-1])
    bag = _open(tmp_path / 'bag', trial=3)
    bag.write_many(messages[:150])
    bag.write_many(messages[150:])
    bag.write(REFERENCE, 6_000, b'\x00\x01\x00\x00' + bytes(12))   # not stamped: no check
    summary = bag.close()
    assert summary.other_trial[STATE] + summary.other_trial[COMMAND] == 300 - len(kept) + 1
    assert summary.duplicate_stamps == {STATE: 1, COMMAND: 0}
    assert summary.counts[STATE] + summary.counts[COMMAND] == len(kept)
    assert summary.count('reference') == 1
    assert (summary.start_ns, summary.end_ns) == (kept[0][0], 6_000)
    assert summary.distinct_stamps[STATE] == summary.counts[STATE] - 1
    with AnyReader([tmp_path / 'bag']) as reader:
        stored = [(t, c.topic, bytes(d)) for c, t, d in reader.messages()
                  if c.topic != REFERENCE]
    assert stored == [(t, topic, d) for t, topic, d in kept]


def test_many_frame_ids_do_not_confuse_the_trial_check(tmp_path: Path) -> None:
    """More distinct frame_ids than the remembered 64, each seen twice."""
    frames = [f'{k}:{"t" * (k % 5)}' for k in range(200)]
    messages = [(i, STATE, _joint_state(i, frames[i % 200])) for i in range(400)]
    bag = _open(tmp_path / 'bag', trial=7)
    bag.write_many(messages)
    summary = bag.close()
    assert summary.counts[STATE] == 2                     # the two samples of "7:tt"
    assert summary.other_trial[STATE] == 398


def test_without_a_trial_every_sample_is_written(tmp_path: Path) -> None:
    bag = _open(tmp_path / 'bag', trial=None)
    bag.write_many([(n, COMMAND, _joint_state(n, str(n))) for n in range(50)])
    assert bag.close().counts[COMMAND] == 50
