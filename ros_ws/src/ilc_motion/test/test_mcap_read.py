"""ilc_motion.mcap_read.read_by_topic: each topic's messages as rosbags' Reader.messages
yields them, in the same order, for bags of several chunks with shuffled and tied times,
compressed chunks or messages, a topic subset, no connections (every message); a broken
chunk refused as rosbags refuses it.
"""
from __future__ import annotations

import random
import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import (CompressionFormat, CompressionMode, Reader, ReaderError,
                             StoragePlugin, Writer)
from rosbags.typesys import Stores, get_typestore

from ilc_motion.mcap_read import read_by_topic

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = (('/slider/state', 'sensor_msgs/msg/JointState'),
          ('/slider/command', 'sensor_msgs/msg/JointState'),
          ('/learner/status', 'std_msgs/msg/String'))


def _write(path: Path, count: int, compression: CompressionMode = CompressionMode.NONE,
           seed: int = 3) -> None:
    """``count`` messages of 40-400 B on the three topics (none on a fourth); their times
    are drawn from a small range, so they tie often and every chunk's range overlaps the
    others'.
    """
    rng = random.Random(seed)
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(compression, CompressionFormat.ZSTD)
    writer.open()
    connections = [writer.add_connection(t, m, typestore=TYPESTORE) for t, m in TOPICS]
    writer.add_connection('/never', 'std_msgs/msg/String', typestore=TYPESTORE)  # no message
    for _ in range(count):
        writer.write(rng.choice(connections), 1_000 + rng.randrange(2_000),
                     rng.randbytes(rng.randrange(40, 400)))
    writer.close()


def _both(path: Path, topics: set[str] | None = None) -> tuple[dict, dict]:
    """read_by_topic, and Reader.messages' messages split by topic in their order."""
    with Reader(path) as reader:
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        fast = read_by_topic(reader, wanted)
        slow: dict[str, list] = {}
        for connection, stamp, data in reader.messages(connections=wanted):
            slow.setdefault(connection.topic, []).append((stamp, bytes(data)))
    return fast, slow


@pytest.mark.parametrize('compression', [CompressionMode.NONE, CompressionMode.STORAGE,
                                         CompressionMode.MESSAGE])
def test_same_messages_in_the_same_order_as_rosbags(tmp_path: Path,
                                                    compression: CompressionMode) -> None:
    """~6.6 MB: seven chunks (storage compression: zstd chunks; message compression: the
    fallback), all topics and one.
    """
    _write(tmp_path / 'bag', 30_000, compression)
    assert len(_chunks(tmp_path / 'bag')) >= 2
    fast, slow = _both(tmp_path / 'bag')
    assert sum(map(len, fast.values())) == 30_000 and set(fast) == {t for t, _ in TOPICS}
    assert fast == slow
    fast, slow = _both(tmp_path / 'bag', {'/slider/command'})
    assert list(fast) == ['/slider/command'] and fast == slow


def test_no_connections_give_every_message_as_rosbags(tmp_path: Path) -> None:
    _write(tmp_path / 'bag', 100)
    fast, slow = _both(tmp_path / 'bag', set())
    assert sum(map(len, fast.values())) == 100 and fast == slow


def _chunks(path: Path) -> list:
    """The chunk index records of the bag's MCAP file (the mcap library's summary)."""
    with next(path.glob('*.mcap')).open('rb') as f:
        return make_reader(f).get_summary().chunk_indexes


def _first_message_record(path: Path) -> int:
    """File offset of the first Message record in the first chunk (uncompressed bag)."""
    chunk = min(_chunks(path), key=lambda c: c.chunk_start_offset)
    data = next(path.glob('*.mcap')).read_bytes()
    pos = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)   # the chunk's records
    while data[pos] != 0x05:
        (length,) = struct.unpack_from('<Q', data, pos + 1)
        pos += 9 + length
    return pos


def test_a_record_running_past_its_chunk_is_refused(tmp_path: Path) -> None:
    _write(tmp_path / 'bag', 200)
    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    struct.pack_into('<Q', data, _first_message_record(tmp_path / 'bag') + 1, 10**7)
    mcap.write_bytes(bytes(data))
    with Reader(tmp_path / 'bag') as reader:
        with pytest.raises(ReaderError):
            read_by_topic(reader, reader.connections)
        with pytest.raises(ReaderError):   # as rosbags itself
            list(reader.messages(connections=reader.connections))
