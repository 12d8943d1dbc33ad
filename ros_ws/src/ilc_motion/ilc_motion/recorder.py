"""Record the ilc-motion topics to rosbag2 MCAP bags, one bag per trial.

:class:`BagRecorder` is an rclpy node that lives in the orchestrator's process
(added to its executor, see :class:`ExecutorThread`, for the node's services only).
It subscribes with ``raw=True`` to every topic of the graph and writes the
serialized CDR bytes unchanged with ``rosbags.rosbag2.Writer(version=9,
storage_plugin=MCAP)``; the message definitions are embedded as ``ros2msg`` schemas
(rosbags typestore ``ROS2_JAZZY`` plus the ``ilc_interfaces`` messages,
:mod:`ilc_motion.interfaces`), so Foxglove, PlotJuggler, ``ros2 bag info``, rosbags'
AnyReader and ``mcap`` + ``mcap-ros2-support`` read the bags.

- The recorder's own thread takes the serialized messages in batches every few ms
  (rcl take, no executor callback per message: half the recorder's CPU time per
  trial, see benchmarks/README.md); a batch is written in receive order, all or none
  of it (:mod:`ilc_motion.mcap_bulk`, through rosbags' public ``Writer.write``).
- Timestamps are receive times [ns since the epoch]: the DDS reception time of each
  message (rmw ``received_timestamp``; the take time where the rmw gives none).
- Latched topics that are re-sent by nobody during a trial (reference,
  feed-forward) are re-written at each :meth:`BagRecorder.start_bag` with the
  last message received earlier, so every trial's bag holds them.
- With the run's graph key (``graph_key``), only the graph's own messages are recorded:
  a state or command whose ``header.frame_id`` lacks the key's tag over its trial, stamp
  and values (:class:`~ilc_motion_common.graph_auth.SampleTagVerifier`, on the CDR bytes),
  and a trial start, reference, trial data, feed-forward or command timing whose tag is
  missing or wrong, is kept out of every bag and out of the latched messages replayed at
  bag start; it is counted (:attr:`BagRecorder.unauthenticated`,
  ``BagSummary.unauthenticated``, with the topic's other publishers in
  ``BagSummary.refused_from``) and logged as the nodes log their refusals. A second,
  different feed-forward tagged k (even with the key's tag) is refused the same way:
  the bags hold the Δu_k the controller applied, the first valid one. Without a key
  every message is recorded, as ``ros2 bag record`` does. ``lffc/parameters`` and
  ``ilc/learner_status`` carry no tag: recorded from anyone.
- Per bag, the recorder counts messages per topic and, for stamped topics
  (state, command), the distinct header stamps, so the orchestrator can check
  that a bag holds exactly N + 1 states and N commands.
- The state and command readers are TRANSIENT_LOCAL (``qos.SAMPLE_WRITER``): after
  DDS re-matches a writer mid-trial (a process paused longer than the participant
  lease), its last ``qos.STREAM.depth`` samples come again, so none is lost. A bag opened for trial
  k (:meth:`BagRecorder.start_bag`) keeps out a sample whose ``header.frame_id``
  names another trial (counted in ``BagSummary.other_trial``).
- The stream subscriptions keep all (reliable, ``KEEP_ALL`` reader history): the
  DDS receive thread queues messages while the recorder's thread catches up, so a
  busy machine delays the recording but loses nothing. A ``KEEP_LAST`` reader of
  depth d drops its oldest untaken sample silently once d are queued (DDS reports
  no loss then): a writer's TRANSIENT_LOCAL replay of its 20,000-sample history on a
  match plus the trial's new samples lost 2-20 samples a match that way (see
  benchmarks/README.md). With ``KEEP_ALL`` the only way to lose a sample is the
  writer's ``KEEP_LAST`` history moving on before the recorder got it, which DDS
  reports (below).
- Loss is never silent: every recorded subscription has a ``message_lost`` event
  callback (rclpy ``SubscriptionEventCallbacks``; served by the executor the node is
  added to); the messages DDS reports lost are counted per topic
  (:attr:`BagRecorder.messages_lost`, and ``BagSummary.messages_lost`` of the bag open
  when DDS reported them; the bag check prints them). Not an error of the bag by
  itself: a re-match's replay may lose samples of earlier trials only; whether the
  bag's own trial is whole is the stamp check's to say.
- Composed mode (``batched``): the composed host's state and command samples come in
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

import struct
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ilc_motion_common import qos as ilc_qos
from ilc_motion_common import topics
from ilc_motion_common import graph_auth
from ilc_motion_common.array_codec import (COMMAND_TIMING_TYPE, FEEDFORWARD_TYPE,
                                           LEARNER_STATUS_TYPE,
                                           LFFC_PARAMETERS_TYPE, SAMPLE_BATCH_TYPE,
                                           TRIAL_DATA_TYPE, TRIAL_START_TYPE,
                                           command_timing_authentic, feedforward_authentic,
                                           read_trial_start, trial_data_authentic)
from ilc_motion_common.graph_auth import GraphKey, SampleTagVerifier
from ilc_motion_common.graph_guard import RefusalLog
from ilc_motion_common.joint_state_cdr import (STAMP, STAMP_OFFSET, JointStateCdrError,
                                               JointStateChecker)
from ilc_motion_common.sample_batch import SampleBatchError, decode, unpack
from ilc_motion_common.topics import RECORDED_SAMPLES

__all__ = ['TopicSpec', 'DEFAULT_TOPICS', 'BagSummary', 'BagRecorder', 'ExecutorThread',
           'make_executor']

#: Builds, from the graph key and a deserializer of the topic's CDR bytes, the test of
#: whether a message of the topic is the graph's own (tagged with the key): a
#: ``(bytes) -> bool``, or for states and commands a SampleTagVerifier (its ``ok``; in
#: composed mode its ``verify``, which refuses a broken sample's whole batch).
Authenticator = Callable[[GraphKey, Callable[[bytes], Any]],
                         'Callable[[bytes], bool] | SampleTagVerifier']


def _sample_tags(kind: bytes) -> Authenticator:
    """States (``kind`` STATE) or commands (COMMAND): the tag checked on the CDR bytes."""
    return lambda key, _deserialize: SampleTagVerifier(key, kind)


def _message_tags(authentic: Callable[[Any, GraphKey], bool]) -> Authenticator:
    """A once-per-trial message: deserialized, then ``authentic(msg, key)``."""
    def build(key: GraphKey, deserialize: Callable[[bytes], Any]) -> Callable[[bytes], bool]:
        def ok(data: bytes) -> bool:
            try:
                return bool(authentic(deserialize(data), key))
            except Exception:  # not even a message of the type: not ours
                return False
        return ok
    return build


#: Trials whose first tagged Δu the recorder remembers (its digest).
_FEEDFORWARDS_REMEMBERED = 64


def _first_feedforwards() -> Callable[[Any, GraphKey], bool]:
    """The feed-forward test: tagged with the key and the first Δu_k of its trial k
    (or the same values again), as pd_controller applies it. A second, different Δu_k
    is kept out of the bag and counted with the refused messages: a bag holds the Δu
    its trial applied only (a player such as Foxglove shows the last /ilc/feedforward
    it read, which would otherwise be the refused one).
    """
    import hashlib

    from ilc_motion_common.array_codec import read_feedforward
    first: dict[int, bytes] = {}

    def authentic(msg: Any, key: GraphKey) -> bool:
        if not feedforward_authentic(msg, key):
            return False
        ff = read_feedforward(msg)
        digest = hashlib.blake2b(ff.values.tobytes(), digest_size=16).digest()
        if ff.trial not in first:
            first[ff.trial] = digest
            for old in sorted(first)[:-_FEEDFORWARDS_REMEMBERED]:
                del first[old]
        return first[ff.trial] == digest
    return authentic


def _start_authentic(msg: Any, key: GraphKey) -> bool:
    read_trial_start(msg, key)   # ValueError with a missing or wrong tag
    return True


def _reference_authentic(msg: Any, key: GraphKey) -> bool:
    from ilc_motion_common.reference_msg import reference_from_msg
    reference_from_msg(msg, key, None)   # ReferenceAuthError with a missing or wrong tag
    return True


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic.

    Attributes:
        name: topic name, relative (resolved in the recorder's namespace).
        msgtype: ROS 2 type name, e.g. ``'sensor_msgs/msg/JointState'``.
        qos: the topic's QoS (reliability, durability and depth of the contract).
        replay_at_bag_start: re-write the last message received before a bag
            starts at the start of that bag (latched once-per-trial topics).
        stamped: the message starts with a ``std_msgs/Header``; count distinct stamps.
        authenticated: how the graph's own messages of the topic are told apart (their
            graph-key tag); None: the topic carries no tag, every message is recorded.
    """

    name: str
    msgtype: str
    qos: QoSProfile
    replay_at_bag_start: bool = False
    stamped: bool = False
    authenticated: Authenticator | None = None


#: The graph's topics (docs/ARCHITECTURE.md, "Topics"). ``clock`` is left out: it
#: repeats the state stamps at 1 kHz; add ``TopicSpec(topics.CLOCK, ...)`` to record it.
DEFAULT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(topics.TRIAL_START, TRIAL_START_TYPE,
              ilc_qos.BY_TOPIC[topics.TRIAL_START],
              authenticated=_message_tags(_start_authentic)),
    TopicSpec(topics.REFERENCE, 'trajectory_msgs/msg/JointTrajectory',
              ilc_qos.BY_TOPIC[topics.REFERENCE], replay_at_bag_start=True,
              authenticated=_message_tags(_reference_authentic)),
    TopicSpec(topics.SLIDER_STATE, 'sensor_msgs/msg/JointState',
              ilc_qos.BY_TOPIC[topics.SLIDER_STATE], stamped=True,
              authenticated=_sample_tags(graph_auth.STATE)),
    TopicSpec(topics.SLIDER_COMMAND, 'sensor_msgs/msg/JointState',
              ilc_qos.BY_TOPIC[topics.SLIDER_COMMAND], stamped=True,
              authenticated=_sample_tags(graph_auth.COMMAND)),
    TopicSpec(topics.TRIAL_DATA, TRIAL_DATA_TYPE,
              ilc_qos.BY_TOPIC[topics.TRIAL_DATA],
              authenticated=_message_tags(trial_data_authentic)),
    TopicSpec(topics.FEEDFORWARD, FEEDFORWARD_TYPE,
              ilc_qos.BY_TOPIC[topics.FEEDFORWARD], replay_at_bag_start=True,
              authenticated=lambda key, deserialize: _message_tags(_first_feedforwards())(
                  key, deserialize)),
    # Not replayed at bag start: a bag holds lffc/parameters only if its trial ran LFFC
    # (the report tells LFFC trials by it).
    TopicSpec(topics.LFFC_PARAMETERS, LFFC_PARAMETERS_TYPE,
              ilc_qos.LFFC_PARAMETERS),
    TopicSpec(topics.LEARNER_STATUS, LEARNER_STATUS_TYPE, ilc_qos.LATCHED,
              replay_at_bag_start=True),
    # wall-clock trials only (slider_sim clock_mode wall_clock): the announcement and
    # the final command timing of the bag's trial; not replayed at bag start.
    TopicSpec(topics.COMMAND_TIMING, COMMAND_TIMING_TYPE, ilc_qos.LATCHED,
              authenticated=_message_tags(command_timing_authentic)),
)

#: What a batched sample of a type must pass to be written (composed mode): a batch with
#: one sample that is not a whole message of its topic's type is refused whole.
#: (JointStateChecker: what decode accepts, ~4× faster for a stream of one layout.)
_SAMPLE_CHECKS = {'sensor_msgs/msg/JointState': JointStateChecker().check}

_LENGTH = struct.Struct('<I')  # CDR string length (frame_id, after the stamp)


def _frame_trial_attempt(data: bytes) -> tuple[int | None, int]:
    """(trial, attempt) of a stamped message's ``header.frame_id`` ("<k>", "<k>:<tag>",
    "<k>.<a>:<tag>") read straight from the CDR bytes (4-byte encapsulation, stamp, then
    the string's uint32 length incl. NUL and its characters): trial None when absent,
    attempt 0 without one.
    """
    if len(data) < 16:
        return None, 0
    (length,) = _LENGTH.unpack_from(data, 12)
    text = bytes(data[16:16 + max(0, min(length - 1, 32))]).split(b':', 1)[0]
    named, _, attempt = text.partition(b'.')
    return (int(named) if named.isdigit() else None,
            int(attempt) if attempt.isdigit() else 0)


def count_on_grid(stamps: Iterable[tuple[int, int]], dt_ns: int, count: int) -> int:
    """How many of the samples n = 0 .. count−1 (stamp n·dt) are among ``stamps``
    ((sec, nanosec) pairs): duplicates, foreign stamps off the grid or past the end
    do not count.
    """
    end = count * dt_ns
    hits = 0
    for sec, nsec in stamps:
        t = sec * 1_000_000_000 + nsec
        if 0 <= t < end and t % dt_ns == 0:
            hits += 1
    return hits


def _keep_all(profile: QoSProfile) -> QoSProfile:
    """A reader of ``profile``'s reliability and durability that keeps every sample until
    taken (``KEEP_ALL``).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=profile.reliability,
                      durability=profile.durability)


def _unused(_data: bytes) -> None:
    """Callback of the recorded subscriptions: never called (the recorder takes them)."""


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` -> the rclpy message class (ImportError if not installed)."""
    import importlib
    pkg, _, name = msgtype.rpartition('/')
    return getattr(importlib.import_module(pkg.replace('/', '.')), name)


def _bag_qos(profile: QoSProfile) -> Any:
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


@dataclass
class BagSummary:
    """What one closed bag holds.

    Attributes:
        path: the bag directory (``metadata.yaml`` + ``*.mcap``).
        counts: messages written per topic (as named in the bag, e.g. ``/slider/state``).
        distinct_stamps: distinct header stamps per stamped topic.
        stamp_sets: those stamps, (sec, nanosec), per stamped topic (see
            :func:`count_on_grid`).
        duplicate_stamps: messages per stamped topic whose stamp was already written
            (e.g. a state 0 the plant resent).
        other_trial: samples per stamped topic not written because their
            ``header.frame_id`` names another trial than the bag's.
        messages_lost: messages per topic that DDS reported lost (rmw
            ``message_lost`` event) while the bag was open (Fast DDS may count a
            run of lost samples as fewer: a lower bound; a topic without a loss is
            absent; in composed mode lost batches count under ``/recorder/samples``).
        refused_batches: why each sample batch refused while the bag was open was
            refused (it is not a SampleBatch, its arrays disagree, or a sample in it
            is not a whole JointState: a foreign or broken batch; if it was the
            host's, the stamp check finds its samples missing).
        unauthenticated: messages per topic not written, received while the bag was
            open, because they lack the graph key's tag (recorder with a key only; a
            topic without one is absent).
        refused_from: per topic of ``unauthenticated``, who may have sent them (the
            publishers of the topic, or in composed mode of ``recorder/samples``, other
            than its producer, at the bag's first refusal).
        start_ns, end_ns: receive time (batched samples: publish time) of the first
            and last message [ns].
        errors: write errors (the recorder keeps going and reports them here).
    """

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    distinct_stamps: dict[str, int] = field(default_factory=dict)
    stamp_sets: dict[str, set[tuple[int, int]]] = field(default_factory=dict)
    duplicate_stamps: dict[str, int] = field(default_factory=dict)
    other_trial: dict[str, int] = field(default_factory=dict)
    messages_lost: dict[str, int] = field(default_factory=dict)
    refused_batches: list[str] = field(default_factory=list)
    unauthenticated: dict[str, int] = field(default_factory=dict)
    refused_from: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    errors: list[str] = field(default_factory=list)

    def count(self, topic: str) -> int:
        """Messages of ``topic`` (with or without the leading slash)."""
        return self.counts.get(topic if topic.startswith('/') else '/' + topic, 0)


class _OpenBag:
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
        # frame_id bytes -> the trial it names (-1: an earlier attempt of the bag's trial)
        self._trial_of: dict[bytes, int | None] = {}
        for spec, resolved in specs:
            self.connections[resolved] = self.writer.add_connection(
                resolved, spec.msgtype, typestore=typestore,
                offered_qos_profiles=[_bag_qos(spec.qos)])
            self.summary.counts[resolved] = 0
            if spec.stamped:
                self.stamps[resolved] = set()
                self.summary.duplicate_stamps[resolved] = 0
                self.summary.other_trial[resolved] = 0

    def _frame_trial(self, data: bytes) -> int | None:
        """The trial the frame_id names (:func:`_frame_trial_attempt`; -1 for an attempt
        before ``min_attempt``), remembered per frame_id (a stream repeats one).
        """
        if len(data) < 16:
            return None
        (length,) = _LENGTH.unpack_from(data, 12)
        frame = data[16:15 + length]
        try:
            return self._trial_of[frame]
        except KeyError:
            if len(self._trial_of) >= 64:   # a flood of frame_ids cannot grow it
                self._trial_of.clear()
            named, attempt = _frame_trial_attempt(data)
            if 0 < attempt < self.min_attempt:
                named = -1
            self._trial_of[frame] = named
            return named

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


class BagRecorder(Node):
    """rclpy node that records the graph's topics, one bag per trial.

    The recorded subscriptions are not served by an executor: the recorder's own
    thread takes their serialized messages every ``drain_period_s`` in batches
    (rcl take, no Python callback per message) and writes each batch in receive
    order; the node's :attr:`subscriptions` leave them out, so an executor the node
    is added to serves only its services. The receive time written is the DDS
    reception time of each message (``received_timestamp``). :meth:`start_bag` and
    :meth:`close_bag` first take what has arrived, so a bag holds exactly the
    messages received while it was open.

    Args:
        topics: what to record (default: :data:`DEFAULT_TOPICS`).
        node_name: name of the recorder node.
        stream_depth: None (default): the per-sample topics' readers keep all
            (``KEEP_ALL``); a number: ``KEEP_LAST`` of that depth (at least the
            contract's), whose overflow is silent: for tests only.
        drain_period_s: how often the recorder's thread takes the arrived messages [s]
            (the reader history holds them meanwhile).
        batched: stamped topics of ``topics`` (relative names, e.g.
            ``topics.SLIDER_STATE``) whose samples come batched on
            ``topics.RECORDED_SAMPLES`` (composed mode) instead of on their own topic.
        graph_key: the run's graph key: record only the messages tagged with it on
            the topics whose spec says how (``TopicSpec.authenticated``); None: record
            every message.
        producers: relative topic name -> the node that publishes it (e.g.
            ``{'slider/state': 'slider_sim'}``): a refusal names the topic's other
            publishers (all of them for a topic not listed).
        **node_kwargs: passed to ``rclpy.node.Node`` (e.g. ``context``, ``namespace``).
    """

    def __init__(self, topics: Iterable[TopicSpec] = DEFAULT_TOPICS,
                 node_name: str = 'ilc_recorder', stream_depth: int | None = None,
                 drain_period_s: float = 0.005, batched: Iterable[str] = (),
                 graph_key: GraphKey | None = None, producers: Mapping[str, str] = {},
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._lock = threading.Lock()        # bag, counts, latched messages
        self._take_lock = threading.Lock()   # one thread takes at a time
        #: the first OSError writing a bag (e.g. ENOSPC: a full disk), None while fine
        self.write_failure: OSError | None = None
        self._bag: _OpenBag | None = None
        self._typestore: Any = None           # rosbags typestore of the bags (start_bag)
        self._specs: list[tuple[TopicSpec, str]] = []
        self._recorded: list[tuple[Any, TopicSpec, str]] = []  # (subscription, spec, topic)
        self._latched: dict[str, bytes] = {}
        self._received: dict[str, int] = {}
        self.take_errors: list[str] = []
        #: messages DDS reported lost per topic since the recorder started
        self.messages_lost: dict[str, int] = {}
        #: messages per topic not recorded since the start: not tagged with the graph key
        self.unauthenticated: dict[str, int] = {}
        self._authentic: dict[str, Callable[[bytes], bool]] = {}   # topic -> test
        self._batch_tags: dict[str, Callable[[bytes], bool]] = {}  # batched topic -> test
        self._refusal_logs: dict[str, RefusalLog] = {}
        self._unlogged: dict[str, int] = {}       # refused, not logged yet (throttle)
        self._next_log: dict[str, float] = {}     # monotonic time of the next log [s]
        topics = tuple(topics)
        batched = set(batched)
        stamped = {spec.name for spec in topics if spec.stamped}
        if not batched <= stamped:
            raise ValueError(f'batched topics {sorted(batched - stamped)} are not stamped '
                             f'topics of the recorder ({sorted(stamped)})')
        #: resolved name -> spec of the topics whose samples come in batches
        self._batched: dict[str, TopicSpec] = {}
        self._batch_sub: Any = None
        for spec in topics:
            if spec.name in batched:
                name = self.resolve_topic_name(spec.name)
                self._specs.append((spec, name))
                self._batched[name] = spec
                self._received[name] = 0
                continue
            profile = spec.qos
            if spec.stamped or profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
                # per-sample topics: keep every sample until the recorder's thread takes it
                profile = (_keep_all(profile) if stream_depth is None else
                           QoSProfile(history=HistoryPolicy.KEEP_LAST,
                                      depth=max(int(profile.depth), stream_depth),
                                      reliability=profile.reliability,
                                      durability=profile.durability))
            else:  # latched: every sample kept until taken, as qos.LATCHED_READER (a
                # foreign writer's flood must not push the graph's message out)
                profile = QoSProfile(history=ilc_qos.LATCHED_READER.history,
                                     depth=max(int(profile.depth), ilc_qos.LATCHED_READER.depth),
                                     reliability=profile.reliability,
                                     durability=profile.durability)
            name = self.resolve_topic_name(spec.name)
            sub = self.create_subscription(
                message_class(spec.msgtype), spec.name, _unused, profile, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=lambda info, topic=name: self._on_lost(topic, info)))
            self._specs.append((spec, sub.topic_name))
            self._recorded.append((sub, spec, sub.topic_name))
            self._received[sub.topic_name] = 0
            self.messages_lost[sub.topic_name] = 0
        if self._batched:
            name = self.resolve_topic_name(RECORDED_SAMPLES)
            self._batch_sub = self.create_subscription(
                message_class(SAMPLE_BATCH_TYPE), RECORDED_SAMPLES, _unused,
                _keep_all(ilc_qos.SAMPLE_BATCH), raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    message_lost=lambda info, topic=name: self._on_lost(topic, info)))
            self.messages_lost[name] = 0
        if graph_key is not None:
            self._authenticate(graph_key, dict(producers))
        self._hidden = {id(sub) for sub, _, _ in self._recorded}
        if self._batch_sub is not None:
            self._hidden.add(id(self._batch_sub))
        self._period_s = drain_period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain_loop, name='ilc-recorder',
                                        daemon=True)
        self._thread.start()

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
            self._refusal_logs[topic] = RefusalLog(self, carrier,
                                                   producers.get(carrier, ''))
            self.unauthenticated[topic] = 0
            self._unlogged[topic] = 0

    def _keep_authentic(self, batch: list[tuple[int, int, TopicSpec, str, bytes]]
                        ) -> dict[str, int]:
        """Remove from ``batch`` the messages without the graph key's tag; returns how
        many of each topic were removed.
        """
        authentic = self._authentic
        kept, refused = [], {}
        for message in batch:
            test = authentic.get(message[3])
            if test is None or test(message[4]):
                kept.append(message)
            else:
                refused[message[3]] = refused.get(message[3], 0) + 1
        if refused:
            batch[:] = kept
        return refused

    def _count_refused(self, refused: dict[str, int]) -> None:
        """Count the unauthenticated messages (since the start and in the open bag, with
        the suspects at the bag's first refusal of a topic) and log them (the first
        refusals of a topic at once, then at most once a second). Under ``_lock``.
        """
        now = time.monotonic()
        bag = self._bag
        for topic, count in refused.items():
            self.unauthenticated[topic] += count
            log = self._refusal_logs[topic]
            if bag is not None:
                counts = bag.summary.unauthenticated
                if topic not in counts:
                    bag.summary.refused_from[topic] = log.suspects()
                counts[topic] = counts.get(topic, 0) + count
            self._unlogged[topic] += count
            if now >= self._next_log.get(topic, 0.0):
                unlogged, self._unlogged[topic] = self._unlogged[topic], 0
                log.refuse(f'{unlogged} {topic} message(s) not recorded', count=unlogged)
                self._next_log[topic] = now + 1.0

    @property
    def subscriptions(self) -> Iterator[Any]:
        """The node's subscriptions an executor may serve: not the recorded ones
        (the recorder's thread takes those itself).
        """
        return (s for s in super().subscriptions if id(s) not in self._hidden)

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

    # -- taking messages (the recorder's thread, or start/close_bag) ---------------------
    def _drain_loop(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._drain()
            except Exception as exc:  # a destroyed context ends recording; reported
                if not self._stop.is_set():  # in the open bag's summary
                    self.take_errors.append(f'recorder thread stopped: {exc!r}')
                return

    def _drain(self) -> None:
        """Take every message that has arrived and file it (bag, counts, latched)."""
        with self._take_lock:
            batch: list[tuple[int, int, TopicSpec, str, bytes]] = []
            for sub, spec, topic in self._recorded:
                with sub.handle:
                    while True:
                        taken = sub.handle.take_message(sub.msg_type, True)
                        if taken is None:
                            break
                        data, info = taken
                        stamp = int(info.get('received_timestamp') or 0) or time.time_ns()
                        batch.append((stamp, len(batch), spec, topic, data))
            unauthenticated: dict[str, int] = {}
            refused = self._take_batches(batch, unauthenticated)
            if not batch and not refused and not unauthenticated:
                return
            if self._authentic:
                for topic, count in self._keep_authentic(batch).items():
                    unauthenticated[topic] = count
            batch.sort(key=lambda m: (m[0], m[1]))  # receive (batched: publish) order
            with self._lock:
                if unauthenticated:
                    self._count_refused(unauthenticated)
                received, latched = self._received, self._latched
                for _, _, spec, topic, data in batch:
                    received[topic] += 1
                    if spec.replay_at_bag_start:
                        latched[topic] = data
                bag = self._bag
                if bag is None:
                    return
                bag.summary.refused_batches += refused
                try:
                    bag.write_many([(stamp, topic, data) for stamp, _, _, topic, data in batch])
                except Exception as exc:  # keep recording; report at close
                    if isinstance(exc, OSError) and self.write_failure is None:
                        self.write_failure = exc   # e.g. ENOSPC: the orchestrator stops
                    names = sorted({topic for _, _, _, topic, _ in batch})
                    bag.summary.errors.append(
                        f'writing {len(batch)} messages of {", ".join(names)}: {exc!r}')

    def _take_batches(self, batch: list[tuple[int, int, TopicSpec, str, bytes]],
                      unauthenticated: dict[str, int]) -> list[str]:
        """Take the arrived sample batches (composed mode) and add their samples of the
        batched topics to ``batch`` (publish time as the stamp); with a graph key only
        those tagged with it, the others counted in ``unauthenticated``. Returns why
        each refused batch was refused.
        """
        sub = self._batch_sub
        if sub is None:
            return []
        refused = []
        tags = self._batch_tags
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    return refused
                try:  # decode, not rclpy: its deserializer prints every failure
                    samples = [(self._batched[s.topic], s) for s in unpack(decode(taken[0]))
                               if s.topic in self._batched]
                    verdicts = []
                    for spec, sample in samples:   # whole messages only, or none
                        tag_ok = tags.get(sample.topic)
                        if tag_ok is not None:     # includes the structure check
                            verdicts.append(tag_ok(sample.data))
                            continue
                        check = _SAMPLE_CHECKS.get(spec.msgtype)
                        if check is not None:
                            check(sample.data)
                        verdicts.append(True)
                except (SampleBatchError, JointStateCdrError) as exc:  # foreign or broken
                    refused.append(str(exc))
                    continue
                for (spec, (topic, stamp, data)), authentic in zip(samples, verdicts):
                    if authentic:
                        batch.append((stamp, len(batch), spec, topic, data))
                    else:
                        unauthenticated[topic] = unauthenticated.get(topic, 0) + 1

    # -- bag control (any thread) ------------------------------------------------------
    def start_bag(self, path: Path | str, trial: int | None = None,
                  min_attempt: int = 0) -> None:
        """Open a new bag at ``path`` (must not exist) and write the last latched
        messages received before (reference, feed-forward) into it. With ``trial``,
        states and commands whose ``header.frame_id`` names another trial, or an
        attempt 0 < a < ``min_attempt`` (the seq of the bag's first ``trial/start``:
        a late sample of an aborted attempt), are kept out.

        Raises:
            RuntimeError: a bag is already open.
            rosbags.rosbag2.WriterError: ``path`` exists.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._drain()  # what arrived before belongs to no bag (latched: to the replay)
        with self._lock:
            if self._bag is not None:
                raise RuntimeError(f'a bag is already open: {self._bag.path}')
            bag = _OpenBag(path, self._specs, trial, self._typestore, min_attempt)
            self._typestore = bag.typestore  # built once (~35 ms): the types do not change
            now = time.time_ns()
            for topic, data in self._latched.items():
                bag.write(topic, now, data)
            self._bag = bag

    def close_bag(self) -> BagSummary | None:
        """Close the open bag (writes the MCAP index and ``metadata.yaml``).

        Returns:
            the bag's summary, or None when no bag was open.
        """
        problem = None
        if self._bag is not None and not self._stop.is_set():
            try:
                self._drain()  # what has arrived belongs to this bag
            except Exception as exc:  # e.g. the context is shut down: close what we have
                problem = f'taking the last messages failed: {exc!r}'
        with self._lock:
            bag, self._bag = self._bag, None
        if bag is None:
            return None
        bag.summary.errors += self.take_errors + ([problem] if problem else [])
        return bag.close()

    @property
    def open_bag_path(self) -> Path | None:
        """Directory of the bag being written, None when no bag is open."""
        with self._lock:
            return None if self._bag is None else self._bag.path

    def bag_count(self, topic: str) -> int:
        """Messages of ``topic`` written to the open bag so far (0 when none is open)."""
        name = topic if topic.startswith('/') else self.resolve_topic_name(topic)
        with self._lock:
            bag = self._bag
            return 0 if bag is None else bag.summary.counts.get(name, 0)

    def bag_distinct_stamps(self, topic: str) -> int:
        """Distinct header stamps of a stamped ``topic`` in the open bag."""
        name = topic if topic.startswith('/') else self.resolve_topic_name(topic)
        with self._lock:
            bag = self._bag
            return 0 if bag is None else len(bag.stamps.get(name, ()))

    def bag_on_grid(self, topic: str, dt_ns: int, count: int) -> int:
        """Samples 0 .. count−1 of a stamped ``topic`` in the open bag
        (:func:`count_on_grid`).
        """
        name = topic if topic.startswith('/') else self.resolve_topic_name(topic)
        with self._lock:
            bag = self._bag
            stamps = set() if bag is None else set(bag.stamps.get(name, ()))
        return count_on_grid(stamps, dt_ns, count)

    def matched_publishers(self, topic: str) -> int:
        """Publishers matched with the recorder's subscription to ``topic`` (0 when it
        does not record ``topic``): wait for them before a bag that must be complete.
        """
        name = topic if topic.startswith('/') else self.resolve_topic_name(topic)
        if name in self._batched:
            return self._batch_sub.get_publisher_count()
        return sum(sub.get_publisher_count() for sub, _, t in self._recorded if t == name)

    def received(self, topic: str) -> int:
        """Messages of ``topic`` received since the recorder started (in or out of bags;
        with a graph key, those tagged with it).
        """
        name = topic if topic.startswith('/') else self.resolve_topic_name(topic)
        with self._lock:
            return self._received.get(name, 0)

    def destroy_node(self) -> None:
        """Stop taking messages, close any open bag, then destroy the node."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.close_bag()
        super().destroy_node()


def make_executor(context: Any, kind: str = 'events') -> Any:
    """An executor for ``context``: ``'events'`` (rclpy.experimental.EventsExecutor,
    the fastest here) or ``'single'`` (SingleThreadedExecutor).
    """
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:  # pragma: no cover - older rclpy
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


class ExecutorThread:
    """Spin an executor in a daemon thread with ``spin_once(timeout)`` until stopped.

    :meth:`stop` ends it (``EventsExecutor.shutdown()`` from another thread while it is
    in ``spin()`` can hang here; a stop flag plus join does not).

    Args:
        executor: the executor, nodes already added.
        period_s: spin_once timeout [s], i.e. the stop latency.
    """

    def __init__(self, executor: Any, period_s: float = 0.05) -> None:
        self.executor = executor
        self._period_s = period_s
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name='ros-executor', daemon=True)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=self._period_s)
        except BaseException as exc:  # surfaced by the owner through .error
            if not self._stop.is_set():
                self.error = exc

    def start(self) -> 'ExecutorThread':
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop spinning, join the thread, shut the executor down."""
        self._stop.set()
        self._thread.join(timeout=timeout_s)
        if not self._thread.is_alive():
            self.executor.shutdown(timeout_sec=timeout_s)
