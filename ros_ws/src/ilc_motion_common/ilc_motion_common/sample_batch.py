"""Batches of serialized samples (``ilc_interfaces/SampleBatch``): the layout's one home.

The composed lockstep host publishes its state and command samples on their topics as
always, and hands each one's CDR bytes to a :class:`SampleBuffer` too; every few ms
the buffer's contents become one ``SampleBatch`` message for the bag recorder
(:func:`SampleBuffer.take` gives the message's fields). Sending the recorder one
message per sample costs the publishing thread an inter-process send and a
cross-CPU wake-up for each sample (about half of a composed trial again); one message
per batch costs that once per ~100 samples.

Layout (ilc_interfaces/msg/SampleBatch.msg): sample i was published on
``topics[topic_index[i]]`` at ``stamp_ns[i]`` [ns since the epoch]; its bytes are
``data[offset_i : offset_i + size[i]]``, offset_i = size[0] + ... + size[i-1].
:func:`unpack` refuses a batch that breaks it (:class:`SampleBatchError`), so a
foreign or truncated batch cannot put garbage into a bag, and :func:`decode` reads
the message's CDR bytes without rclpy (whose deserializer prints a line for every
malformed message: a foreign publisher flooded the orchestrator's console with them).
No rclpy import.
"""
from __future__ import annotations

import array
import struct
import sys
from collections import deque
from typing import Any, Iterator, NamedTuple, Sequence

__all__ = ['SampleBatchError', 'Sample', 'SampleBuffer', 'Batch', 'decode', 'unpack']


class SampleBatchError(ValueError):
    """A SampleBatch whose arrays do not agree with each other (see the module doc)."""


class Sample(NamedTuple):
    """One serialized sample of a batch."""

    topic: str       #: resolved topic name it was published on
    stamp_ns: int    #: publish time [ns since the epoch]
    data: bytes      #: its CDR bytes


class SampleBuffer:
    """The samples published since the last :meth:`take`, in publish order. :meth:`add`
    and :meth:`take` may run in different threads (a deque's append and popleft are
    atomic: no sample is lost between them).

    Args:
        topics: the resolved topic names samples may name (their index is the
            ``topic`` argument of :meth:`add`); at most 256.
    """

    def __init__(self, topics: Sequence[str] = ()) -> None:
        self.topics: list[str] = []
        self._samples: deque[tuple[int, int, bytes]] = deque()
        for topic in topics:
            self.topic_index(topic)

    def topic_index(self, topic: str) -> int:
        """The index of ``topic`` (added when new).

        Raises:
            SampleBatchError: a 257th topic.
        """
        if topic not in self.topics:
            if len(self.topics) == 256:
                raise SampleBatchError('a batch names at most 256 topics (uint8 index)')
            self.topics.append(topic)
        return self.topics.index(topic)

    def add(self, topic: int, stamp_ns: int, data: bytes) -> None:
        """Keep one sample: topic index, publish time [ns], CDR bytes (the hot path:
        one deque append).
        """
        self._samples.append((topic, stamp_ns, data))

    def __len__(self) -> int:
        return len(self._samples)

    def take(self, limit: int | None = None) -> dict[str, Any] | None:
        """The fields of one SampleBatch holding the samples kept since the last take,
        the oldest ``limit`` of them at most (``SampleBatch(**fields)``), and forget
        them; None when there are none.
        """
        count = len(self._samples) if limit is None else min(limit, len(self._samples))
        if not count:
            return None
        pop = self._samples.popleft
        samples = [pop() for _ in range(count)]
        index, stamps, chunks = zip(*samples)
        return {'topics': list(self.topics),
                'topic_index': array.array('B', index),
                'stamp_ns': array.array('q', stamps),
                'size': array.array('I', map(len, chunks)),
                'data': array.array('B', b''.join(chunks))}


class Batch(NamedTuple):
    """The fields of one SampleBatch as :func:`decode` reads them."""

    topics: list[str]
    topic_index: bytes
    stamp_ns: array.array[int]   # 'q'
    size: array.array[int]       # 'I'
    data: memoryview


_U32 = struct.Struct('<I')
_ENCAPSULATION = b'\x00\x01'   # CDR little endian (options: the 2 bytes after)


def decode(message: bytes) -> Batch:
    """The fields of a serialized ``ilc_interfaces/msg/SampleBatch`` (little-endian CDR
    as Fast-CDR writes it: alignment counted after the 4-byte encapsulation header, a
    sequence's uint32 count aligned to 4, int64 elements aligned to 8 when there is at
    least one; up to 7 bytes after the last field: rclpy's serialized messages end
    on an 8-byte boundary, and padding bytes are not always zero).

    Raises:
        SampleBatchError: not such a message (another encoding, a count or a string
            running past the end, bytes left over).
    """
    view = memoryview(message).cast('B')
    if len(view) < 4 or bytes(view[:2]) != _ENCAPSULATION:
        raise SampleBatchError('not a little-endian CDR message')
    body = view[4:]
    pos = 0

    def count_at(width: int, align: int) -> tuple[int, int]:
        """(element count, start of the elements) of the sequence at ``pos``."""
        start = (pos + 3) & ~3
        if start + 4 > len(body):
            raise SampleBatchError('the message ends inside a sequence length')
        (count,) = _U32.unpack_from(body, start)
        first = start + 4
        if count and align > 4:
            first = (first + align - 1) & ~(align - 1)
        if first + count * width > len(body):
            raise SampleBatchError(f'a sequence of {count} elements runs past the end')
        return count, first

    count, pos = count_at(1, 1)
    topics = []
    for _ in range(count):
        length, start = count_at(1, 1)
        if length == 0 or body[start + length - 1] != 0:
            raise SampleBatchError('a topic name is not a NUL-terminated string')
        topics.append(bytes(body[start:start + length - 1]).decode('utf-8', 'replace'))
        pos = start + length
    count, pos = count_at(1, 1)
    topic_index = bytes(body[pos:pos + count])
    pos += count
    arrays = []
    for typecode, width in (('q', 8), ('I', 4)):
        count, pos = count_at(width, width)
        values = array.array(typecode)
        values.frombytes(body[pos:pos + count * width])
        if sys.byteorder != 'little':  # pragma: no cover - big-endian hosts
            values.byteswap()
        arrays.append(values)
        pos += count * width
    count, pos = count_at(1, 1)
    data = body[pos:pos + count]
    if len(body) - (pos + count) > 7:
        raise SampleBatchError(f'{len(body) - pos - count} bytes after the last field')
    return Batch(topics, topic_index, arrays[0], arrays[1], data)


def unpack(batch: Any) -> Iterator[Sample]:
    """The samples of a SampleBatch (a :class:`Batch`, an rclpy or a rosbags message),
    in order.

    Raises:
        SampleBatchError: the per-sample arrays differ in length, an index names no
            topic, or the sizes do not add up to the data's length. Nothing is
            yielded then: the whole batch is checked first.
    """
    topics, index = list(batch.topics), batch.topic_index
    stamps, sizes, data = batch.stamp_ns, batch.size, memoryview(batch.data).cast('B')
    count = len(stamps)
    if not len(index) == len(sizes) == count:
        raise SampleBatchError(f'{len(index)} topic indices, {count} stamps and '
                               f'{len(sizes)} sizes: they must be as many')
    if count and max(index) >= len(topics):
        raise SampleBatchError(f'a topic index {max(index)} with {len(topics)} topics')
    total = sum(sizes)
    if total != len(data):
        raise SampleBatchError(f'the sizes add up to {total} bytes, the data has {len(data)}')
    offset = 0
    for i in range(count):
        end = offset + sizes[i]
        yield Sample(topics[index[i]], int(stamps[i]), data[offset:end].tobytes())
        offset = end
