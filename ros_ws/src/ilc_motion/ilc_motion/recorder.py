"""Record the ilc-motion topics to rosbag2 MCAP bags, one bag per trial.

:class:`BagRecorder` is an rclpy node that lives in the orchestrator's process
(added to its executor, see :class:`~ilc_motion.executor_thread.ExecutorThread`, for
the node's services only). It subscribes with ``raw=True`` to every topic of the graph
(:mod:`ilc_motion.recorder_topics`) and writes the serialized CDR bytes unchanged
(:mod:`ilc_motion.bag_writer`).

- The recorder's own thread takes the serialized messages in batches every few ms
  (rcl take, no executor callback per message: half the recorder's CPU time per
  trial, see benchmarks/README.md); a batch is written in receive order.
- Timestamps are receive times [ns since the epoch]: the DDS reception time of each
  message (rmw ``received_timestamp``; the take time where the rmw gives none).
- Latched topics that are re-sent by nobody during a trial (reference,
  feed-forward) are re-written at each :meth:`BagRecorder.start_bag` with the
  last message received earlier, so every trial's bag holds them.
- With the run's graph key (``graph_key``), only the graph's own messages are recorded
  (:mod:`ilc_motion.recorder_topics` says which); the others are counted
  (:attr:`BagRecorder.unauthenticated`, ``BagSummary.unauthenticated``, with the
  topic's other publishers in ``BagSummary.refused_from``) and logged as the nodes log
  their refusals.
- Per bag, the recorder counts messages per topic and, for stamped topics
  (state, command), the distinct header stamps, so the orchestrator can check
  that a bag holds exactly N + 1 states and N commands (:mod:`ilc_motion.bag_rules`).
- The state and command readers are TRANSIENT_LOCAL (``qos.SAMPLE_WRITER``): after
  DDS re-matches a writer mid-trial (a process paused longer than the participant
  lease), its last ``qos.STREAM.depth`` samples come again, so none is lost. A bag opened for trial
  k (:meth:`BagRecorder.start_bag`) keeps out a sample whose ``header.frame_id``
  names another trial (counted in ``BagSummary.other_trial``).
- The stream subscriptions keep all (``KEEP_ALL``, :func:`~ilc_motion.recorder_topics.reader_qos`):
  a busy machine delays the recording but loses nothing.
- Loss is never silent: the bag's counts say whether it is whole
  (:mod:`ilc_motion.bag_policy`); without a graph key every recorded subscription also
  has a ``message_lost`` event callback (rclpy ``SubscriptionEventCallbacks``; served by
  the executor the node is added to; ``loss_events``); the messages DDS reports lost
  are counted per topic
  (:attr:`BagRecorder.messages_lost`, and ``BagSummary.messages_lost`` of the bag open
  when DDS reported them; the bag check prints them). Not an error of the bag by
  itself: a re-match's replay may lose samples of earlier trials only; whether the
  bag's own trial is whole is the stamp check's to say.
- Composed mode (``batched``): the composed host's state and command samples come in
  batches on ``recorder/samples`` (:mod:`ilc_motion.recorder_intake`).
- The readers (subscriptions, loss events, tag tests) are set up by
  :class:`ilc_motion.recorder_readers.RecorderReaders`.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

from rclpy.node import Node

from ilc_motion_common.graph_auth import GraphKey
from ilc_motion_common.joint_state_cdr import JointStateCdrError
from ilc_motion_common.sample_batch import SampleBatchError

from .bag_rules import BagSummary, count_on_grid
from .bag_writer import OpenBag
from .recorder_intake import Refusals, Taken, batch_samples, keep_authentic
from .recorder_readers import RecorderReaders
from .recorder_topics import DEFAULT_TOPICS, TopicSpec

__all__ = ['BagRecorder']


class BagRecorder(RecorderReaders, Node):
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
        loss_events: count the ``message_lost`` events (:attr:`messages_lost`); None
            (default): only without a ``graph_key``. Not for a recorder that foreign
            writers reach (the run's, which has the key): under a flood
            that loses samples, rmw_fastrtps's ``take_event`` and its ``on_sample_lost``
            take the same two locks in opposite orders (ros2/rmw_fastrtps#890) and
            deadlock the executor's thread with the interpreter lock held, so the
            whole process stops; the bag's counts still say whether it is whole.
        **node_kwargs: passed to ``rclpy.node.Node`` (e.g. ``context``, ``namespace``).
    """

    def __init__(self, topics: Iterable[TopicSpec] = DEFAULT_TOPICS,
                 node_name: str = 'ilc_recorder', stream_depth: int | None = None,
                 drain_period_s: float = 0.005, batched: Iterable[str] = (),
                 graph_key: GraphKey | None = None, producers: Mapping[str, str] = {},
                 loss_events: bool | None = None, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self._lock = threading.Lock()        # bag, counts, latched messages
        self._take_lock = threading.Lock()   # one thread takes at a time
        #: the first OSError writing a bag (e.g. ENOSPC: a full disk), None while fine
        self.write_failure: OSError | None = None
        self._bag: OpenBag | None = None
        self._typestore: Any = None           # rosbags typestore of the bags (start_bag)
        self._specs: list[tuple[TopicSpec, str]] = []
        self._recorded: list[tuple[Any, TopicSpec, str]] = []  # (subscription, spec, topic)
        self._latched: dict[str, bytes] = {}
        self._received: dict[str, int] = {}
        self.take_errors: list[str] = []
        self._refusals = Refusals()
        #: messages DDS reported lost per topic since the recorder started
        self.messages_lost: dict[str, int] = {}
        #: messages per topic not recorded since the start: not tagged with the graph key
        self.unauthenticated: dict[str, int] = self._refusals.counts
        self._loss_events = graph_key is None if loss_events is None else loss_events
        self._authentic: dict[str, Callable[[bytes], bool]] = {}   # topic -> test
        self._batch_tags: dict[str, Callable[[bytes], bool]] = {}  # batched topic -> test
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
            else:
                self._subscribe(spec, stream_depth)
        if self._batched:
            self._subscribe_batches()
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

    @property
    def subscriptions(self) -> Iterator[Any]:
        """The node's subscriptions an executor may serve: not the recorded ones
        (the recorder's thread takes those itself).
        """
        return (s for s in super().subscriptions if id(s) not in self._hidden)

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
            batch = self._take_recorded()
            unauthenticated: dict[str, int] = {}
            refused = self._take_batches(batch, unauthenticated)
            if not batch and not refused and not unauthenticated:
                return
            if self._authentic:
                for topic, count in keep_authentic(batch, self._authentic).items():
                    unauthenticated[topic] = count
            batch.sort(key=lambda m: (m[0], m[1]))  # receive (batched: publish) order
            with self._lock:
                self._file(batch, refused, unauthenticated)

    def _take_recorded(self) -> list[Taken]:
        """Take the arrived messages of the recorded subscriptions, stamped with their
        receive time [ns] (the take time where the rmw gives none).
        """
        batch: list[Taken] = []
        for sub, spec, topic in self._recorded:
            with sub.handle:
                while True:
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    data, info = taken
                    stamp = int(info.get('received_timestamp') or 0) or time.time_ns()
                    batch.append((stamp, len(batch), spec, topic, data))
        return batch

    def _file(self, batch: list[Taken], refused: list[str],
              unauthenticated: dict[str, int]) -> None:
        """Count the taken messages, keep the latest latched ones and write them to the
        open bag (a write error is kept in its summary). Under ``_lock``.
        """
        if unauthenticated:
            self._refusals.count(unauthenticated, None if self._bag is None
                                 else self._bag.summary, time.monotonic())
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

    def _take_batches(self, batch: list[Taken], unauthenticated: dict[str, int]
                      ) -> list[str]:
        """Take the arrived sample batches (composed mode) and add their samples of the
        batched topics to ``batch`` (publish time as the stamp); with a graph key only
        those tagged with it, the others counted in ``unauthenticated``. Returns why
        each refused batch was refused.
        """
        sub = self._batch_sub
        if sub is None:
            return []
        refused = []
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    return refused
                try:  # decode, not rclpy: its deserializer prints every failure
                    samples = batch_samples(taken[0], self._batched, self._batch_tags)
                except (SampleBatchError, JointStateCdrError) as exc:  # foreign or broken
                    refused.append(str(exc))
                    continue
                for spec, (topic, stamp, data), authentic in samples:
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
            bag = OpenBag(path, self._specs, trial, self._typestore, min_attempt)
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
