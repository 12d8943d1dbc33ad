"""record_tap: the composed host's state and command samples, batched for the recorder.

In ``lockstep_host`` the plant and the controller publish one message per sample on
``slider/state`` and ``slider/command`` as always; the node in this process that reads
each (the other hosted node) gets it without leaving the process. A bag recorder in
another process subscribed to those topics costs the publishing thread an
inter-process send and a cross-CPU wake-up per sample: about half of a composed
trial again. So the hosted nodes' stream publishers are wrapped
(:meth:`RecordTap.tap`): each sample's CDR bytes and publish time also go to a
buffer, and every :data:`FLUSH_PERIOD_S` the buffer becomes one
``ilc_interfaces/SampleBatch`` on ``recorder/samples`` (``qos.SAMPLE_BATCH``), which
the orchestrator's recorder unpacks into the bag (``BagRecorder(batched=...)``).

What this changes: the bag's state and command messages are the bytes the hosted
nodes published, logged at their publish time (not the recorder's receive time),
and samples another node publishes on those topics are not recorded in composed mode.
Batches are published while nobody subscribes too (a late, TRANSIENT_LOCAL joiner gets
the last :data:`~ilc_motion_common.qos.SAMPLE_BATCH` depth of them): a list append per
sample and a publish every 10 ms. A tapped publisher may publish from another thread
(slider_sim's wall-clock loop): the buffer is thread-safe.
"""
from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from ilc_interfaces.msg import SampleBatch
from ilc_motion_common import qos, topics
from ilc_motion_common.sample_batch import SampleBuffer

from . import RECORD_TAP

__all__ = ['FLUSH_PERIOD_S', 'MAX_BATCH_SAMPLES', 'TappedPublisher', 'RecordTap']

#: How often the buffered samples are sent [s].
FLUSH_PERIOD_S = 0.01
#: The most samples one batch holds (~12 KB of JointStates): bounds the memory of the
#: batch writer's history (``qos.SAMPLE_BATCH`` depth × this); more go in more batches.
MAX_BATCH_SAMPLES = 128


class TappedPublisher:
    """A raw publisher that also hands every serialized sample to the tap's buffer.

    Only ``publish(bytes)`` is wrapped; every other attribute is the publisher's.
    """

    __slots__ = ('_publisher', '_add', '_index')

    def __init__(self, publisher: Any, buffer: SampleBuffer) -> None:
        self._publisher = publisher
        self._add = buffer.add
        self._index = buffer.topic_index(publisher.topic_name)

    def publish(self, data: bytes) -> None:
        """Publish the CDR bytes ``data`` and keep them, stamped with the time now [ns]."""
        if not isinstance(data, bytes):
            raise TypeError(f'a tapped publisher publishes serialized bytes, not '
                            f'{type(data).__name__}')
        stamp = time.time_ns()
        self._publisher.publish(data)
        self._add(self._index, stamp, data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._publisher, name)


class RecordTap(Node):
    """The node that sends the tapped samples to the recorder in batches."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(RECORD_TAP, **node_kwargs)
        self._buffer = SampleBuffer()
        self._pub = self.create_publisher(SampleBatch, topics.RECORDED_SAMPLES,
                                          qos.SAMPLE_BATCH)
        self._timer = self.create_timer(FLUSH_PERIOD_S, self.flush)
        self.batches_sent = 0

    def tap(self, publisher: Any) -> TappedPublisher:
        """``publisher`` (raw bytes only), wrapped so that its samples are batched too."""
        return TappedPublisher(publisher, self._buffer)

    def flush(self) -> None:
        """Publish the samples kept since the last flush, in batches of at most
        :data:`MAX_BATCH_SAMPLES` (none kept: nothing).
        """
        while (fields := self._buffer.take(MAX_BATCH_SAMPLES)) is not None:
            self._pub.publish(SampleBatch(**fields))
            self.batches_sent += 1

    def destroy_node(self) -> None:
        """Send what is left, then destroy the node."""
        self.flush()
        super().destroy_node()
