"""Read a rosbags ``Reader``'s messages in bulk: what ``Reader.messages`` yields, faster.

``rosbags.rosbag2.Reader.messages`` costs ~7 µs a message here (a ``BytesIO``, a
named tuple and a generator step per MCAP Message record, then a ``heapq.merge``
comparing those tuples): reading the 20,000 states and commands of a 10 s trial bag
took ~0.15 s, most of the report's time per bag (benchmarks/README.md).
:func:`read_by_topic` walks each chunk's records with ``struct.unpack_from`` on the
chunk's bytes instead, and gives each topic's messages in the order rosbags gives
them. A unit test compares the two on bags of several chunks, shuffled and tied
times and compressed chunks.

It uses the internals of rosbags' readers (``DirectoryReader.storages``,
``McapReader.chunks``, its file and ``decompress``), which is why rosbags is pinned
(constraints.txt); anything else (a single-file reader, SQLite storage, per-message
compression, an MCAP file without a chunk index) goes through ``Reader.messages``.
No rclpy import.
"""
from __future__ import annotations

import struct
from typing import Any, Collection

from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader, decompress

__all__ = ['read_by_topic']

_RECORD = struct.Struct('<BQ')       # opcode, record length [bytes]
_MESSAGE = struct.Struct('<HIQQ')    # channel id, sequence, log time, publish time [ns]
_OPCODE_MESSAGE = 0x05


def read_by_topic(reader: Any, connections: Collection[Any]
                  ) -> dict[str, list[tuple[int, bytes]]]:
    """Topic -> (log time [ns], CDR bytes) of its messages on ``connections`` (of the open
    ``rosbags.rosbag2.Reader`` ``reader``; none: all of them), in the order
    ``reader.messages(connections=connections)`` gives them; a topic without a message
    is left out.

    That order, per topic: file by file; within a file by log time, a tie in chunk
    order and within a chunk in record order (rosbags sorts each chunk stably and
    merges the chunks by time, then chunk offset). So here each file's messages of a
    topic are gathered chunk by chunk in record order, then sorted stably by time.

    Raises:
        rosbags.rosbag2.ReaderError: a chunk is broken (as ``Reader.messages``).
    """
    if not connections:
        connections = reader.connections
    storage = reader.storage
    out: dict[str, list[tuple[int, bytes]]] = {}
    if (type(storage) is not DirectoryReader or storage.metadata.compression_mode == 'message'
            or not all(type(s) is McapReader and s.chunks for s in storage.storages)):
        for connection, log_time, data in reader.messages(connections=connections):
            out.setdefault(connection.topic, []).append((log_time, data))
        return out
    for mcap in storage.storages:
        topic_of = _channel_topics(mcap, connections)
        if not topic_of:
            continue
        gathered: dict[str, list[tuple[int, bytes]]] = {}
        for chunk in sorted(mcap.chunks, key=lambda c: c.chunk_start_offset):
            if any(chunk.channel_count.get(cid, 0) for cid in topic_of):
                _chunk_messages(mcap, chunk, topic_of, gathered)
        for topic, messages in gathered.items():
            if messages:
                messages.sort(key=lambda m: m[0])
                out.setdefault(topic, []).extend(messages)
    return out


def _channel_topics(mcap: Any, connections: Collection[Any]) -> dict[int, str]:
    """Channel id -> topic of the file's connections that match one of ``connections``
    (as ``DirectoryReader.messages`` matches them).
    """
    topic_of = {}
    for own in mcap.connections:
        for wanted in connections:
            if (wanted.topic == own.topic and wanted.msgtype == own.msgtype
                    and wanted.ext == own.ext
                    and (not own.digest or not wanted.digest or wanted.digest == own.digest)):
                topic_of[own.id] = wanted.topic
                break
    return topic_of


def _chunk_messages(mcap: Any, chunk: Any, topic_of: dict[int, str],
                    out: dict[str, list[tuple[int, bytes]]]) -> None:
    """Append (log time, bytes) of one chunk's messages on ``topic_of``'s channels to
    ``out[topic]``, in record order.
    """
    bio = mcap.bio
    # the Chunk record: opcode and length (9 bytes), start and end time, uncompressed
    # size (24), CRC (4), compression string (4 + n), compressed size (8), then the data
    bio.seek(chunk.chunk_start_offset + 9 + 24)
    (crc,) = struct.unpack('<I', bio.read(4))
    bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
    raw = decompress(bio.read(chunk.compressed_size), chunk.compression,
                     chunk.uncompressed_size, crc)
    view = memoryview(raw)
    record, message = _RECORD.unpack_from, _MESSAGE.unpack_from
    lists = {cid: out.setdefault(topic, []) for cid, topic in topic_of.items()}
    pos, end = 0, len(raw)
    low, high = chunk.message_start_time, chunk.message_end_time + 1
    while pos < end:
        if pos + 9 > end:
            raise ReaderError('a chunk ends inside a record header')
        opcode, length = record(raw, pos)
        body = pos + 9
        pos = body + length
        if pos > end:
            raise ReaderError('a record runs past the end of its chunk')
        if opcode != _OPCODE_MESSAGE:
            continue
        if length < 22:
            raise ReaderError('a message record shorter than its header')
        channel, _, log_time, _ = message(raw, body)
        messages = lists.get(channel)
        if messages is not None and low <= log_time < high:   # rosbags' filter
            messages.append((log_time, view[body + 22:pos].tobytes()))
