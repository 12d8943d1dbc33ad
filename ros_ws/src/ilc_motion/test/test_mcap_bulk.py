"""ilc_motion.mcap_bulk.BulkWriter: a bag of real JointState and String messages written
in batches holds, field by field, the messages written (rosbags' AnyReader and the mcap
library with mcap-ros2-support both decode them), the same files as rosbags'
Writer.write once per message; a foreign connection is refused before anything is written.
"""
from __future__ import annotations

import random
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from ilc_motion.mcap_bulk import BulkWriter

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE, STRING = 'sensor_msgs/msg/JointState', 'std_msgs/msg/String'
TOPICS = (('/slider/state', JOINT_STATE), ('/slider/command', JOINT_STATE),
          ('/learner/status', STRING))


def _fields(msg) -> tuple:
    """The fields of a decoded JointState or String (rosbags or mcap-ros2 object)."""
    if hasattr(msg, 'data'):
        return (str(msg.data),)
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
            list(msg.name), [float(x) for x in msg.position],
            [float(x) for x in msg.velocity], [float(x) for x in msg.effort])


def _messages(count: int, seed: int = 1) -> list[tuple[int, int, bytes, tuple]]:
    """(topic index, log time [ns], CDR bytes, fields): stamps not in order, 1-3 joints."""
    import numpy as np
    rng = random.Random(seed)
    Header, Time = TYPESTORE.types['std_msgs/msg/Header'], TYPESTORE.types[
        'builtin_interfaces/msg/Time']
    out = []
    for i in range(count):
        topic = rng.randrange(len(TOPICS))
        if TOPICS[topic][1] == STRING:
            msg = TYPESTORE.types[STRING](data=f'status {i} ' + 'x' * rng.randrange(300))
        else:
            joints = rng.randrange(1, 4)
            msg = TYPESTORE.types[JOINT_STATE](
                header=Header(stamp=Time(sec=i // 1000, nanosec=(i % 1000) * 10**6),
                              frame_id=f'trial {i % 7}'),
                name=[f'j{j}' for j in range(joints)],
                position=np.array([rng.uniform(-1, 1) for _ in range(joints)]),
                velocity=np.array([rng.uniform(-1, 1) for _ in range(joints)]),
                effort=np.array([rng.uniform(-10, 10) for _ in range(joints)]))
        out.append((topic, 1_700_000_000_000_000_000 + rng.randrange(10**10),
                    bytes(TYPESTORE.serialize_cdr(msg, TOPICS[topic][1])), _fields(msg)))
    return out


def _open(path: Path) -> tuple[Writer, list]:
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    return writer, [writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                    for topic, msgtype in TOPICS]


def _write_bulk(path: Path, messages, seed: int = 2) -> None:
    """``messages`` in batches of 0 to 3,000 messages (BulkWriter)."""
    writer, connections = _open(path)
    bulk, rng, start = BulkWriter(writer), random.Random(seed), 0
    while start < len(messages):
        size = rng.choice([0, 1, 7, 300, 3000])
        bulk.write([(connections[t], s, d) for t, s, d, _ in messages[start:start + size]])
        start += size
    writer.close()


def _expected(messages) -> list[tuple[str, int, tuple]]:
    return sorted((TOPICS[t][0], s, f) for t, s, _, f in messages)


def test_batches_hold_the_messages_field_by_field_for_both_readers(tmp_path: Path) -> None:
    """~20,000 messages (several 1 MiB chunks): topics, types, counts and every field
    as written, through AnyReader and through mcap + mcap-ros2-support.
    """
    messages = _messages(20_000)
    bag = tmp_path / 'bag'
    _write_bulk(bag, messages)
    with AnyReader([bag]) as reader:
        assert {(c.topic, c.msgtype, c.msgcount) for c in reader.connections} == {
            (topic, msgtype, sum(TOPICS[t][0] == topic for t, *_ in messages))
            for topic, msgtype in TOPICS}
        read = sorted((c.topic, t, _fields(reader.deserialize(d, c.msgtype)))
                      for c, t, d in reader.messages())
    assert read == _expected(messages)
    with next(bag.glob('*.mcap')).open('rb') as f:
        mcap = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = mcap.get_summary().statistics
        assert stats.message_count == len(messages)
        decoded = sorted((channel.topic, message.log_time, _fields(msg))
                         for schema, channel, message, msg in mcap.iter_decoded_messages())
        types = {channel.topic: schema.name
                 for schema, channel, _ in mcap.iter_messages()}
    assert decoded == _expected(messages)
    assert types == dict(TOPICS)


def test_the_same_files_as_rosbags_writing_one_message_at_a_time(tmp_path: Path) -> None:
    messages = _messages(3_000, seed=4)
    _write_bulk(tmp_path / 'bulk' / 'bag', messages)
    writer, connections = _open(tmp_path / 'one' / 'bag')
    for t, s, d, _ in messages:
        writer.write(connections[t], s, d)
    writer.close()
    files = [{p.name: p.read_bytes() for p in sorted((tmp_path / w / 'bag').iterdir())}
             for w in ('bulk', 'one')]
    assert files[0] == files[1]


def test_a_foreign_connection_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    writer, connections = _open(tmp_path / 'a')
    other, foreign = _open(tmp_path / 'b')
    bulk = BulkWriter(writer)
    with pytest.raises(WriterError, match='unknown connection'):
        bulk.write([(connections[0], 1, b'x' * 50), (foreign[1], 2, b'y' * 50)])
    writer.close()
    other.close()
    with AnyReader([tmp_path / 'a']) as reader:
        assert list(reader.messages()) == []
    with pytest.raises(WriterError, match='not opened'):
        bulk.write([(connections[0], 1, b'x' * 50)])
