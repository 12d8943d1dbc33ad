"""Open, write and close one rosbag2 MCAP bag of the recorder (:class:`OpenBag`).

The bag is written with ``rosbags.rosbag2.Writer(version=9, storage_plugin=MCAP)``,
the serialized CDR bytes unchanged; the message definitions are embedded as
``ros2msg`` schemas (rosbags typestore ``ROS2_JAZZY`` plus the ``ilc_interfaces``
messages, :mod:`ilc_motion.interfaces`), so Foxglove, PlotJuggler, ``ros2 bag info``,
rosbags' AnyReader and ``mcap`` + ``mcap-ros2-support`` read the bags. A batch of
messages is written in its order, all or none of it (:mod:`ilc_motion.mcap_bulk`,
through rosbags' public ``Writer.write``). The bookkeeping rules (trial of a sample,
distinct stamps) are :mod:`ilc_motion.bag_rules`'.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ilc_motion_common.joint_state_cdr import STAMP, STAMP_OFFSET

from .bag_rules import BagSummary, FrameTrials
from .recorder_topics import TopicSpec

__all__ = ['OpenBag', 'bag_qos']


def bag_qos(profile: QoSProfile) -> Any:
    """Rosbags ``Qos`` (offered QoS in metadata.yaml) of an rclpy profile."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    history = (QosHistory.KEEP_ALL if profile.history == HistoryPolicy.KEEP_ALL
               else QosHistory.KEEP_LAST)
    reliability = (QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
                   else QosReliability.BEST_EFFORT)
    durability = (QosDurability.TRANSIENT_LOCAL
                  if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  else QosDurability.VOLATILE)
    zero = QosTime(sec=0, nsec=0)
    return Qos(history=history, depth=int(profile.depth), reliability=reliability,
               durability=durability, deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


class OpenBag:
    """The writer and the bookkeeping of the bag being written."""

    def __init__(self, path: Path, specs: Sequence[tuple[TopicSpec, str]],
                 trial: int | None = None, typestore: Any = None,
                 min_attempt: int = 0) -> None:
        """``typestore``: rosbags typestore of every recorded type (Jazzy +
        ilc_interfaces: the bag embeds their schemas); None builds one (~35 ms).
        ``min_attempt``: a sample of an attempt 0 < a < min_attempt (a late sample of
        an aborted attempt of the trial) is kept out, as one of another trial.
        """
        from rosbags.rosbag2 import StoragePlugin, Writer

        from .interfaces import typestore as interfaces_typestore
        from .mcap_bulk import BulkWriter
        typestore = interfaces_typestore() if typestore is None else typestore
        self.path = path
        self.trial = trial
        self.min_attempt = min_attempt
        self.typestore = typestore
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.bulk = BulkWriter(self.writer)
        self.connections: dict[str, Any] = {}
        self.summary = BagSummary(path=path)
        self.stamps: dict[str, set[tuple[int, int]]] = {}
        self._frame_trial = FrameTrials(min_attempt)
        for spec, resolved in specs:
            self.connections[resolved] = self.writer.add_connection(
                resolved, spec.msgtype, typestore=typestore,
                offered_qos_profiles=[bag_qos(spec.qos)])
            self.summary.counts[resolved] = 0
            if spec.stamped:
                self.stamps[resolved] = set()
                self.summary.duplicate_stamps[resolved] = 0
                self.summary.other_trial[resolved] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one message of ``topic`` received at ``stamp_ns`` [ns] (:meth:`write_many`)."""
        self.write_many([(stamp_ns, topic, data)])

    def write_many(self, messages: Iterable[tuple[int, str, bytes]]) -> None:
        """Write messages (receive time [ns], topic, CDR bytes) in their order, all or
        none (:class:`~ilc_motion.mcap_bulk.BulkWriter`). A stamped message whose
        frame_id names another trial is kept out and counted; the header stamps of the
        others are kept (duplicates counted). The counts grow only once the messages are
        written.
        """
        summary, stamps, trial = self.summary, self.stamps, self.trial
        connections = self.connections
        out: list[tuple[Any, int, bytes]] = []
        written: dict[str, int] = {}
        for stamp_ns, topic, data in messages:
            seen = stamps.get(topic)
            if seen is not None:
                if trial is not None:
                    named = self._frame_trial(data)
                    if named is not None and named != trial:
                        summary.other_trial[topic] += 1
                        continue
                if len(data) >= 12:
                    stamp = STAMP.unpack_from(data, STAMP_OFFSET)
                    if stamp in seen:
                        summary.duplicate_stamps[topic] += 1
                    else:
                        seen.add(stamp)
            out.append((connections[topic], stamp_ns, data))
            written[topic] = written.get(topic, 0) + 1
        if not out:
            return
        self.bulk.write(out)
        for topic, count in written.items():
            summary.counts[topic] += count
        if not summary.start_ns:
            summary.start_ns = out[0][1]
        summary.end_ns = max(summary.end_ns, max(stamp for _, stamp, _ in out))

    def close(self) -> BagSummary:
        self.writer.close()
        self.summary.distinct_stamps = {t: len(s) for t, s in self.stamps.items()}
        self.summary.stamp_sets = self.stamps
        return self.summary
