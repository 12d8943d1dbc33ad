"""ilc_motion_common.sample_batch: the batches the composed host sends the recorder."""
from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

from ilc_motion_common.sample_batch import Sample, SampleBatchError, SampleBuffer, unpack

STATE, COMMAND = '/slider/state', '/slider/command'


def test_a_batch_gives_back_every_sample_in_order_through_cdr() -> None:
    """SampleBuffer.take -> ilc_interfaces/SampleBatch -> CDR -> unpack: the same
    samples (topic, publish time, bytes), in publish order; the buffer is empty after.
    """
    pytest.importorskip('rclpy')
    from ilc_interfaces.msg import SampleBatch
    from rclpy.serialization import deserialize_message, serialize_message

    buffer = SampleBuffer([STATE])
    sent = [Sample(STATE, 1_000 + i, bytes([0, 1, 0, 0, i]) * (i + 1)) for i in range(5)]
    sent.insert(2, Sample(COMMAND, 1_500, b''))       # an empty sample keeps its place
    for sample in sent:
        buffer.add(buffer.topic_index(sample.topic), sample.stamp_ns, sample.data)
    assert len(buffer) == len(sent)
    batches = [buffer.take(limit=4), buffer.take(limit=4)]   # at most 4 samples a batch
    assert all(b is not None and b['topics'] == [STATE, COMMAND] for b in batches)
    assert buffer.take() is None and len(buffer) == 0
    got = [s for b in batches
           for s in unpack(deserialize_message(serialize_message(SampleBatch(**b)),
                                               SampleBatch))]
    assert [len(b['stamp_ns']) for b in batches] == [4, 2] and got == sent


def _batch(**fields):
    base = {'topics': [STATE], 'topic_index': [0, 0], 'stamp_ns': [1, 2], 'size': [2, 3],
            'data': b'abcde'}
    return SimpleNamespace(**{**base, **fields})


@pytest.mark.parametrize('fields, says', [
    ({'stamp_ns': [1]}, 'must be as many'),
    ({'size': [5]}, 'must be as many'),
    ({'topic_index': [0, 1]}, 'topic index 1 with 1 topics'),
    ({'size': [2, 4]}, 'add up to 6 bytes, the data has 5'),
    ({'data': b'abcdef'}, 'add up to 5 bytes, the data has 6'),
])
def test_a_batch_whose_arrays_disagree_is_refused_whole(fields, says) -> None:
    assert list(unpack(_batch())) == [Sample(STATE, 1, b'ab'), Sample(STATE, 2, b'cde')]
    with pytest.raises(SampleBatchError, match=says):
        next(unpack(_batch(**fields)))


def test_no_sample_is_lost_when_add_and_take_run_in_two_threads() -> None:
    """The wall-clock plant publishes from its own thread while the executor takes."""
    buffer = SampleBuffer([STATE])
    count, taken = 200_000, []

    def publish() -> None:
        for i in range(count):
            buffer.add(0, i, b'')

    thread = threading.Thread(target=publish)
    thread.start()
    while thread.is_alive():
        fields = buffer.take()
        if fields is not None:
            taken.extend(fields['stamp_ns'])
    thread.join()
    taken.extend((buffer.take() or {'stamp_ns': []})['stamp_ns'])
    assert taken == list(range(count))


def test_at_most_256_topics() -> None:
    buffer = SampleBuffer([f'/t{i}' for i in range(256)])
    assert buffer.topic_index('/t255') == 255
    with pytest.raises(SampleBatchError, match='256'):
        buffer.topic_index('/t256')


def _serialized(fields: dict) -> bytes:
    from ilc_interfaces.msg import SampleBatch
    from rclpy.serialization import serialize_message
    return serialize_message(SampleBatch(**fields))


@pytest.mark.parametrize('samples', [0, 1, 3, 128])
def test_decode_reads_what_rclpy_writes(samples: int) -> None:
    """:func:`decode` (no rclpy) gives the fields rclpy serialized: empty batches, odd string
    and data lengths (the int64 stamps' alignment) included.
    """
    pytest.importorskip('rclpy')
    import random
    from ilc_motion_common.sample_batch import decode
    rng = random.Random(samples)
    buffer = SampleBuffer(['/a', '/slider/state', '/ns/slider/command'][:1 + samples % 3])
    sent = [Sample(buffer.topics[rng.randrange(len(buffer.topics))], rng.getrandbits(62),
                   bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 120))))
            for _ in range(samples)]
    for sample in sent:
        buffer.add(buffer.topic_index(sample.topic), sample.stamp_ns, sample.data)
    fields = buffer.take() or {'topics': buffer.topics, 'topic_index': b'',
                               'stamp_ns': [], 'size': [], 'data': b''}
    batch = decode(_serialized(fields))
    assert batch.topics == buffer.topics and list(unpack(batch)) == sent


def test_decode_refuses_every_truncation_and_other_bytes() -> None:
    """Cut short anywhere (beyond the zero padding DDS may add back), or not CDR at all:
    SampleBatchError, never another exception and never a print.
    """
    pytest.importorskip('rclpy')
    from ilc_motion_common.sample_batch import decode
    buffer = SampleBuffer([STATE, COMMAND])
    for i in range(5):
        buffer.add(i % 2, 10 * i, bytes(range(i * 7)))
    wire = _serialized(buffer.take())
    for cut in range(len(wire)):
        with pytest.raises(SampleBatchError):
            list(unpack(decode(wire[:cut])))
    with pytest.raises(SampleBatchError, match='little-endian'):
        decode(b'\x00\x00\x00\x00' + wire[4:])
    with pytest.raises(SampleBatchError, match='after the last field'):
        decode(wire + bytes(8))  # rclpy pads to 8 bytes at most
