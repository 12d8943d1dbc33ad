"""Write many messages to a rosbags MCAP bag at once, the bytes ``Writer.write`` would write.

``rosbags.rosbag2.Writer.write`` costs ~7 µs a message here (a ``BytesIO`` and five
small writes per MCAP Message record, the connection looked up in a list of
dataclasses): at the composed host's 20,000 samples a second that was the bag
recorder's largest cost (benchmarks/README.md). :class:`BulkWriter` appends the
records of a whole list of messages to the storage's open chunk with one
``struct`` pack each and one write, and closes a chunk where ``Writer.write`` would
(after the message that takes it past 1 MiB), so the bag's files are byte for byte
those of ``Writer.write`` called once per message (a unit test compares them).

It uses the internals of rosbags' MCAP storage (``McapWriter.chunk``, ``close_chunk``,
the statistics ``Writer.close`` reads), which is why rosbags is pinned
(constraints.txt) and why :class:`BulkWriter` falls back to ``Writer.write`` per
message for any other storage or with per-message compression.
"""
from __future__ import annotations

import struct
from collections import Counter
from typing import Any, Sequence

from rosbags.rosbag2 import WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter

__all__ = ['BulkWriter']

#: MCAP Message record up to its data: opcode 0x05, record length (uint64), channel id
#: (uint16), sequence (uint32, 0 as rosbags writes it), log time and publish time [ns].
_MESSAGE = struct.Struct('<BQHIQQ')
_OPCODE_MESSAGE = 0x05
_BODY = _MESSAGE.size - 9          # the record's length counts what follows its 9 bytes
#: rosbags' McapWriter closes its chunk after the message that takes it past this [bytes].
_CHUNK_LIMIT = 2 ** 20


class BulkWriter:
    """Appends messages to an open ``rosbags.rosbag2.Writer`` (MCAP storage) in bulk.

    Args:
        writer: an open Writer; its connections are added before :meth:`write`.
    """

    def __init__(self, writer: Any) -> None:
        self._writer = writer
        storage = writer.storage
        self._bulk = (type(storage) is McapWriter
                      and writer.compression_mode != CompressionMode.MESSAGE)

    def write(self, messages: Sequence[tuple[Any, int, bytes]]) -> None:
        """Write ``messages``: (connection, timestamp [ns], CDR bytes), in that order.

        Raises:
            rosbags.rosbag2.WriterError: the bag is closed, or a connection is not one
                of its own (nothing is written then).
        """
        writer = self._writer
        if writer.storage is None:
            raise WriterError('Bag was not opened.')
        if not messages:
            return
        if not self._bulk:
            for connection, stamp_ns, data in messages:
                writer.write(connection, stamp_ns, data)
            return
        storage = writer.storage
        own = writer.connections                  # connection i has id i + 1
        for connection in {id(c): c for c, _, _ in messages}.values():
            if not (0 < connection.id <= len(own) and own[connection.id - 1] is connection):
                raise WriterError(f'Tried to write to unknown connection {connection!r}.')
        pack = _MESSAGE.pack
        head = _MESSAGE.size
        stamps = [stamp_ns for _, stamp_ns, _ in messages]
        parts: list[bytes] = []
        chunk = storage.chunk
        offset = chunk.bio.tell()
        index = chunk.msgs
        first = 0                                   # the first message in this chunk
        for i, (connection, stamp_ns, data) in enumerate(messages):
            index[connection.id].append((stamp_ns, offset))
            parts += (pack(_OPCODE_MESSAGE, _BODY + len(data), connection.id, 0, stamp_ns,
                           stamp_ns), data)
            offset += head + len(data)
            if offset > _CHUNK_LIMIT:   # as McapWriter.write: close the chunk after it
                self._end_chunk(stamps[first:i + 1], parts)
                storage.close_chunk()   # rosbags opens the next
                chunk = storage.chunk
                offset, index, first = 0, chunk.msgs, i + 1
                parts = []
        if first < len(messages):
            self._end_chunk(stamps[first:], parts)
        low, high = min(stamps), max(stamps)
        storage.message_start_time = min(storage.message_start_time, low)
        storage.message_end_time = max(storage.message_end_time, high)
        writer.min_timestamp = min(writer.min_timestamp, low)
        writer.max_timestamp = max(writer.max_timestamp, high)
        for cid, count in Counter(connection.id for connection, _, _ in messages).items():
            storage.channel_stats[cid] += count
            writer.counts[cid] += count

    def _end_chunk(self, stamps: list[int], parts: list[bytes]) -> None:
        """Append ``parts`` (the records of messages logged at ``stamps``, at least one)
        to the open chunk and widen its time range to theirs.
        """
        chunk = self._writer.storage.chunk
        chunk.bio.write(b''.join(parts))
        chunk.message_start_time = min(chunk.message_start_time, min(stamps))
        chunk.message_end_time = max(chunk.message_end_time, max(stamps))
