"""The bag recorder's readers (:class:`RecorderReaders`, a part of
:class:`ilc_motion.recorder.BagRecorder`): one raw subscription per recorded topic for
the recorder's thread to take, the composed host's sample batches, the ``message_lost``
event counts (``loss_events``) and, with the graph key, each topic's tag test and
refusal log. The rules are in :mod:`ilc_motion.recorder`'s docstring.
"""
from __future__ import annotations

from functools import partial
from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks

from ilc_motion_common import qos as ilc_qos
from ilc_motion_common.array_codec import SAMPLE_BATCH_TYPE
from ilc_motion_common.graph_auth import GraphKey, SampleTagVerifier
from ilc_motion_common.graph_guard import RefusalLog
from ilc_motion_common.topics import RECORDED_SAMPLES

from .recorder_topics import TopicSpec, keep_all, message_class, reader_qos


def _unused(_data: bytes) -> None:
    """Callback of the recorded subscriptions: never called (the recorder takes them)."""


class RecorderReaders:
    """The recorder's subscriptions, on the node's attributes (set by its constructor)."""

    def _subscribe(self, spec: TopicSpec, stream_depth: int | None) -> None:
        """Subscribe to ``spec``'s topic for the recorder's thread to take (a reader
        that keeps what arrives until taken) and count its losses.
        """
        name = self.resolve_topic_name(spec.name)
        sub = self.create_subscription(
            message_class(spec.msgtype), spec.name, _unused, reader_qos(spec, stream_depth),
            raw=True, event_callbacks=self._lost_callbacks(name))
        self._specs.append((spec, sub.topic_name))
        self._recorded.append((sub, spec, sub.topic_name))
        self._received[sub.topic_name] = 0
        self.messages_lost[sub.topic_name] = 0

    def _subscribe_batches(self) -> None:
        """Subscribe to the composed host's sample batches (``recorder/samples``)."""
        name = self.resolve_topic_name(RECORDED_SAMPLES)
        self._batch_sub = self.create_subscription(
            message_class(SAMPLE_BATCH_TYPE), RECORDED_SAMPLES, _unused,
            keep_all(ilc_qos.SAMPLE_BATCH), raw=True, event_callbacks=self._lost_callbacks(name))
        self.messages_lost[name] = 0

    def _lost_callbacks(self, topic: str) -> SubscriptionEventCallbacks | None:
        """The ``message_lost`` event callback of ``topic``'s reader (none without
        ``loss_events``).
        """
        if not self._loss_events:
            return None
        return SubscriptionEventCallbacks(message_lost=lambda info: self._on_lost(topic, info))

    def _authenticate(self, key: GraphKey, producers: dict[str, str]) -> None:
        """The tag test and the refusal log of every recorded topic whose spec has one
        (messages deserialized by rclpy: a rosbags typestore would cost ~0.4 s of CPU in
        the start, the graph's busiest seconds).
        """
        from rclpy.serialization import deserialize_message
        batched_carrier = RECORDED_SAMPLES
        for spec, topic in self._specs:
            if spec.authenticated is None:
                continue
            test = spec.authenticated(key, partial(deserialize_message,
                                                   message_type=message_class(spec.msgtype)))
            if isinstance(test, SampleTagVerifier):
                test = test.verify if topic in self._batched else test.ok
            if topic in self._batched:   # checked with the batch's structure check
                self._batch_tags[topic] = test
            else:
                self._authentic[topic] = test
            carrier = batched_carrier if topic in self._batched else spec.name
            self._refusals.add_topic(topic, RefusalLog(self, carrier,
                                                       producers.get(carrier, '')))

    def _on_lost(self, topic: str, info: Any) -> None:
        """``message_lost`` event of the subscription to ``topic``: count the loss
        (since the start and in the open bag, whose summary then names it).
        """
        lost = int(info.total_count_change)
        with self._lock:
            self.messages_lost[topic] = self.messages_lost.get(topic, 0) + lost
            if self._bag is not None:
                counts = self._bag.summary.messages_lost
                counts[topic] = counts.get(topic, 0) + lost
