"""The topics the bag recorder records (:class:`TopicSpec`, :data:`DEFAULT_TOPICS`).

With the run's graph key (``graph_key``), the recorder records only the graph's own
messages: a state or command whose ``header.frame_id`` lacks the key's tag over its
trial, stamp and values (:class:`~ilc_motion_common.graph_auth.SampleTagVerifier`, on
the CDR bytes), and a trial start, reference, trial data, feed-forward or command
timing whose tag is missing or wrong, is kept out of every bag and out of the latched
messages replayed at bag start. A second, different feed-forward tagged k (even with
the key's tag) is refused the same way: the bags hold the Δu_k the controller applied,
the first valid one. Without a key every message is recorded, as ``ros2 bag record``
does. ``lffc/parameters`` and ``ilc/learner_status`` carry no tag: recorded from
anyone.

The stream subscriptions keep all (reliable, ``KEEP_ALL`` reader history): the
DDS receive thread queues messages while the recorder's thread catches up, so a
busy machine delays the recording but loses nothing. A ``KEEP_LAST`` reader of
depth d drops its oldest untaken sample silently once d are queued (DDS reports
no loss then): a writer's TRANSIENT_LOCAL replay of its 20,000-sample history on a
match plus the trial's new samples lost 2-20 samples a match that way (see
benchmarks/README.md). With ``KEEP_ALL`` the only way to lose a sample is the
writer's ``KEEP_LAST`` history moving on before the recorder got it, which DDS
reports (the recorder counts it, :attr:`~ilc_motion.recorder.BagRecorder.messages_lost`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile

from ilc_motion_common import qos as ilc_qos
from ilc_motion_common import topics
from ilc_motion_common import graph_auth
from ilc_motion_common.array_codec import (COMMAND_TIMING_TYPE, FEEDFORWARD_TYPE,
                                           LEARNER_STATUS_TYPE,
                                           LFFC_PARAMETERS_TYPE,
                                           TRIAL_DATA_TYPE, TRIAL_START_TYPE,
                                           command_timing_authentic, feedforward_authentic,
                                           read_trial_start, trial_data_authentic)
from ilc_motion_common.graph_auth import GraphKey, SampleTagVerifier

__all__ = ['Authenticator', 'TopicSpec', 'DEFAULT_TOPICS', 'keep_all', 'message_class',
           'reader_qos']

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


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` -> the rclpy message class (ImportError if not installed)."""
    import importlib
    pkg, _, name = msgtype.rpartition('/')
    return getattr(importlib.import_module(pkg.replace('/', '.')), name)


def keep_all(profile: QoSProfile) -> QoSProfile:
    """A reader of ``profile``'s reliability and durability that keeps every sample until
    taken (``KEEP_ALL``).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=profile.reliability,
                      durability=profile.durability)


def reader_qos(spec: TopicSpec, stream_depth: int | None = None) -> QoSProfile:
    """The recorder's reader of ``spec``'s topic: one that keeps what arrives until the
    recorder's thread takes it. ``stream_depth``: None keeps all of a per-sample topic
    (``KEEP_ALL``); a number: ``KEEP_LAST`` of that depth (at least the contract's),
    whose overflow is silent: for tests only.
    """
    profile = spec.qos
    if spec.stamped or profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
        # per-sample topics: keep every sample until the recorder's thread takes it
        return (keep_all(profile) if stream_depth is None else
                QoSProfile(history=HistoryPolicy.KEEP_LAST,
                           depth=max(int(profile.depth), stream_depth),
                           reliability=profile.reliability,
                           durability=profile.durability))
    # latched: every sample kept until taken, as qos.LATCHED_READER (a foreign writer's
    # flood must not push the graph's message out)
    return QoSProfile(history=ilc_qos.LATCHED_READER.history,
                      depth=max(int(profile.depth), ilc_qos.LATCHED_READER.depth),
                      reliability=profile.reliability,
                      durability=profile.durability)
