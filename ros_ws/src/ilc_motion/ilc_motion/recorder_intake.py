"""Which taken messages the bag recorder files (no rclpy): the graph key's tag test
(:func:`keep_authentic`) and, in composed mode, the samples of a ``SampleBatch``
(:func:`batch_samples`); the count and the log of the messages refused for a missing
or wrong tag (:class:`Refusals`).

Composed mode (``batched``): the composed host's state and command samples come in
batches on ``recorder/samples`` (``ilc_interfaces/SampleBatch`` from its
``record_tap``, :mod:`ilc_motion_common.sample_batch`), not one message per sample:
an inter-process send per sample cost the host's thread +45-50 % of a trial. The
recorder unpacks each batch into the bag's ``slider/state`` and ``slider/command``
messages (the bytes the host's nodes published, logged at their publish time) and
does not subscribe to those topics itself: another node's samples on them are not
recorded then. A batch that is not a SampleBatch, whose arrays disagree or with a
sample that is not a whole JointState is refused whole (``BagSummary.refused_batches``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Mapping

from ilc_motion_common.joint_state_cdr import JointStateChecker
from ilc_motion_common.sample_batch import Sample, decode, unpack

if TYPE_CHECKING:
    from ilc_motion_common.graph_guard import RefusalLog

    from .bag_rules import BagSummary
    from .recorder_topics import TopicSpec

__all__ = ['Refusals', 'Taken', 'batch_samples', 'keep_authentic']

#: A taken message: (receive time [ns] (batched: publish time), arrival index, its
#: topic's spec, resolved topic name, CDR bytes).
Taken = tuple[int, int, 'TopicSpec', str, bytes]

#: What a batched sample of a type must pass to be written (composed mode): a batch with
#: one sample that is not a whole message of its topic's type is refused whole.
#: (JointStateChecker: what decode accepts, ~4× faster for a stream of one layout.)
_SAMPLE_CHECKS = {'sensor_msgs/msg/JointState': JointStateChecker().check}


def keep_authentic(batch: list[Taken], authentic: Mapping[str, Callable[[bytes], bool]]
                   ) -> dict[str, int]:
    """Remove from ``batch`` the messages without the graph key's tag (``authentic``:
    resolved topic -> its tag test; a topic without one keeps all); returns how many of
    each topic were removed.
    """
    kept: list[Taken] = []
    refused: dict[str, int] = {}
    for message in batch:
        test = authentic.get(message[3])
        if test is None or test(message[4]):
            kept.append(message)
        else:
            refused[message[3]] = refused.get(message[3], 0) + 1
    if refused:
        batch[:] = kept
    return refused


def batch_samples(message: bytes, batched: Mapping[str, TopicSpec],
                  tags: Mapping[str, Callable[[bytes], bool]]
                  ) -> list[tuple[TopicSpec, Sample, bool]]:
    """The samples of the batched topics (``batched``: resolved name -> spec) in the
    ``SampleBatch`` CDR bytes ``message``, each with whether it passed its topic's tag
    test (``tags``; a topic without one: True).

    Raises:
        SampleBatchError, JointStateCdrError: the batch is foreign or broken (not a
            SampleBatch, or a sample that is not a whole message): refuse it whole.
    """
    samples = [(batched[s.topic], s) for s in unpack(decode(message)) if s.topic in batched]
    out = []
    for spec, sample in samples:   # whole messages only, or none
        tag_ok = tags.get(sample.topic)
        if tag_ok is not None:     # includes the structure check
            out.append((spec, sample, tag_ok(sample.data)))
            continue
        check = _SAMPLE_CHECKS.get(spec.msgtype)
        if check is not None:
            check(sample.data)
        out.append((spec, sample, True))
    return out


class Refusals:
    """The messages not recorded for lack of the graph key's tag, per resolved topic:
    counted (:attr:`counts`, since the start) and logged.
    """

    def __init__(self) -> None:
        #: messages per topic not recorded since the start
        self.counts: dict[str, int] = {}
        self._logs: dict[str, RefusalLog] = {}
        self._unlogged: dict[str, int] = {}       # refused, not logged yet (throttle)
        self._next_log: dict[str, float] = {}     # monotonic time of the next log [s]

    def add_topic(self, topic: str, log: RefusalLog) -> None:
        """Count the refusals of ``topic`` and log them to ``log``."""
        self._logs[topic] = log
        self.counts[topic] = 0
        self._unlogged[topic] = 0

    def count(self, refused: Mapping[str, int], summary: BagSummary | None,
              now: float) -> None:
        """Count the refused messages (per topic; since the start and in the open bag's
        ``summary``, with the suspects at the bag's first refusal of a topic) and log
        them (the first refusals of a topic at once, then at most once a second;
        ``now``: monotonic time [s]).
        """
        for topic, count in refused.items():
            self.counts[topic] += count
            log = self._logs[topic]
            if summary is not None:
                counts = summary.unauthenticated
                if topic not in counts:
                    summary.refused_from[topic] = log.suspects()
                counts[topic] = counts.get(topic, 0) + count
            self._unlogged[topic] += count
            if now >= self._next_log.get(topic, 0.0):
                unlogged, self._unlogged[topic] = self._unlogged[topic], 0
                log.refuse(f'{unlogged} {topic} message(s) not recorded', count=unlogged)
                self._next_log[topic] = now + 1.0
