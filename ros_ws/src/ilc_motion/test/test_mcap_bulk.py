"""ilc_motion.mcap_bulk.BulkWriter: the same bag, byte for byte, as rosbags' Writer.write
called once per message; errors as Writer.write's; the fallback for other settings.
"""
from __future__ import annotations

import random
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import (CompressionFormat, CompressionMode, StoragePlugin, Writer,
                             WriterError)
from rosbags.typesys import Stores, get_typestore

from ilc_motion.mcap_bulk import BulkWriter

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = (('/slider/state', 'sensor_msgs/msg/JointState'),
          ('/slider/command', 'sensor_msgs/msg/JointState'),
          ('/learner/status', 'std_msgs/msg/String'))


def _messages(count: int, seed: int = 1) -> list[tuple[int, int, bytes]]:
    """(topic index, stamp [ns], bytes): sizes 40-400 B, stamps not in order."""
    rng = random.Random(seed)
    return [(rng.randrange(len(TOPICS)), 1_700_000_000_000_000_000 + rng.randrange(10**10),
             rng.randbytes(rng.randrange(40, 400))) for _ in range(count)]


def _open(path: Path, compression: CompressionMode = CompressionMode.NONE
          ) -> tuple[Writer, list]:
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(compression, CompressionFormat.ZSTD)
    writer.open()
    return writer, [writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                    for topic, msgtype in TOPICS]


def _files(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


def _write_both(tmp_path: Path, messages, slices,
                compression: CompressionMode = CompressionMode.NONE) -> tuple[Path, Path]:
    """The messages written per message (Writer.write) and in ``slices`` (BulkWriter)."""
    one, bulk = tmp_path / 'one' / 'bag', tmp_path / 'bulk' / 'bag'
    writer, connections = _open(one, compression)
    for topic, stamp, data in messages:
        writer.write(connections[topic], stamp, data)
    writer.close()
    writer, connections = _open(bulk, compression)
    bulk_writer = BulkWriter(writer)
    start = 0
    for size in slices:
        bulk_writer.write([(connections[t], s, d) for t, s, d in messages[start:start + size]])
        start += size
    assert start == len(messages)
    writer.close()
    return one, bulk


def test_bulk_bag_is_byte_for_byte_the_per_message_bag(tmp_path: Path) -> None:
    """~6.6 MB of messages (several 1 MiB chunks, one closed inside a slice), written
    in slices of 0 to 3,000 messages: the same .mcap and metadata.yaml.
    """
    messages = _messages(30_000)
    rng = random.Random(2)
    slices, left = [], len(messages)
    while left:
        size = min(left, rng.choice([0, 1, 7, 300, 3000]))
        slices.append(size)
        left -= size
    one, bulk = _write_both(tmp_path, messages, slices)
    assert _files(one) == _files(bulk)
    with AnyReader([bulk]) as reader:
        read = sorted((c.topic, t, bytes(d)) for c, t, d in reader.messages())
    assert read == sorted((TOPICS[i][0], s, d) for i, s, d in messages)


def test_falls_back_to_writer_write_with_per_message_compression(tmp_path: Path) -> None:
    messages = _messages(500)
    one, bulk = _write_both(tmp_path, messages, [200, 300], CompressionMode.MESSAGE)
    assert _files(one) == _files(bulk)


def test_a_foreign_connection_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    writer, connections = _open(tmp_path / 'a')
    other, foreign = _open(tmp_path / 'b')
    bulk = BulkWriter(writer)
    with pytest.raises(WriterError, match='unknown connection'):
        bulk.write([(connections[0], 1, b'x' * 50), (foreign[1], 2, b'y' * 50)])
    assert sum(writer.counts.values()) == 0
    assert writer.storage.chunk.msgs == {}
    writer.close()
    other.close()
    with pytest.raises(WriterError, match='not opened'):
        bulk.write([(connections[0], 1, b'x' * 50)])
