"""The recorder's counting and completeness rules, on the CDR bytes (no rclpy).

- :class:`BagSummary`: what one closed bag holds (counts, stamps, what was kept out).
- A stamped message (state, command) names its trial and attempt in its
  ``header.frame_id`` (:func:`frame_trial_attempt`); a bag opened for trial k keeps
  out a sample that names another trial, or an earlier, aborted attempt of k
  (:class:`FrameTrials`), counted in ``BagSummary.other_trial``.
- :func:`count_on_grid`: how many of a trial's samples 0 .. N−1 a bag's stamps hold,
  the orchestrator's check that a bag holds exactly N + 1 states and N commands.
- :func:`trial_message_counts`: how many messages of each once-per-trial topic (every
  recorded topic but the stamped state and command) a complete trial bag holds, and
  :func:`short_counts`, the topics a bag holds fewer of.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

from ilc_motion_common import topics

__all__ = ['BagSummary', 'FrameTrials', 'count_on_grid', 'frame_trial_attempt',
           'lffc_parameter_messages', 'short_counts', 'trial_message_counts']

_LENGTH = struct.Struct('<I')  # CDR string length (frame_id, after the stamp)

#: frame_ids whose trial :class:`FrameTrials` remembers (a flood cannot grow it)
_FRAMES_REMEMBERED = 64


def frame_trial_attempt(data: bytes) -> tuple[int | None, int]:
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


class FrameTrials:
    """The trial a stamped message's frame_id names, for a bag of one trial.

    Args:
        min_attempt: an attempt 0 < a < min_attempt (a late sample of an aborted
            attempt of the bag's trial) is reported as trial -1, one of another trial.
    """

    def __init__(self, min_attempt: int = 0) -> None:
        self.min_attempt = min_attempt
        # frame_id bytes -> the trial it names (-1: an earlier attempt of the bag's trial)
        self._trial_of: dict[bytes, int | None] = {}

    def __call__(self, data: bytes) -> int | None:
        """The trial the frame_id names (:func:`frame_trial_attempt`; -1 for an attempt
        before ``min_attempt``), remembered per frame_id (a stream repeats one).
        """
        if len(data) < 16:
            return None
        (length,) = _LENGTH.unpack_from(data, 12)
        frame = data[16:15 + length]
        try:
            return self._trial_of[frame]
        except KeyError:
            if len(self._trial_of) >= _FRAMES_REMEMBERED:
                self._trial_of.clear()
            named, attempt = frame_trial_attempt(data)
            if 0 < attempt < self.min_attempt:
                named = -1
            self._trial_of[frame] = named
            return named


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


def lffc_parameter_messages(n_samples: int, every: int) -> int:
    """``lffc/parameters`` messages of an LFFC trial of N = ``n_samples`` samples:
    pd_controller publishes one after every ``every`` samples (m = every, 2·every, ...)
    and one at m = N.
    """
    if every < 1:
        raise ValueError(f'lffc_publish_every must be >= 1, got {every}')
    return n_samples // every + (1 if n_samples % every else 0)


def trial_message_counts(n_samples: int, replayed: Mapping[str, int],
                         lffc_every: int | None = None,
                         wall_clock: bool = False) -> dict[str, int]:
    """How many messages of each once-per-trial topic a whole trial's bag holds at least.

    Per relative topic name (``ilc_motion_common.topics``), for N = ``n_samples``:

    - ``trial/start``: 1, the one the orchestrator publishes once the bag is open
      (not replayed at bag start);
    - ``reference``: 1 (the latched reference replayed at bag start, or received in it);
    - ``ilc/trial_data``: 1, the trial's;
    - ``ilc/feedforward`` and ``ilc/learner_status``: those ``replayed`` at bag start
      (the latched Δu_k and the learner's last status) + 1, the learner's Δu_{k+1} and
      the status it publishes with it;
    - ``lffc/parameters`` (``lffc_every`` given: an LFFC trial, pd_controller's
      ``lffc_publish_every``): :func:`lffc_parameter_messages`;
    - ``slider/command_timing`` (``wall_clock``): 2, the trial's announcement and its
      final counts.

    A topic not in the result may hold any number (none in a PD or ILC trial's
    ``lffc/parameters``, in a lock-step trial's command timing).
    """
    counts = {topics.TRIAL_START: 1, topics.REFERENCE: 1, topics.TRIAL_DATA: 1,
              topics.FEEDFORWARD: replayed.get(topics.FEEDFORWARD, 0) + 1,
              topics.LEARNER_STATUS: replayed.get(topics.LEARNER_STATUS, 0) + 1}
    if lffc_every is not None:
        counts[topics.LFFC_PARAMETERS] = lffc_parameter_messages(n_samples, lffc_every)
    if wall_clock:
        counts[topics.COMMAND_TIMING] = 2
    return counts


def short_counts(count: Callable[[str], int], needed: Mapping[str, int]
                 ) -> list[tuple[str, int, int]]:
    """(topic, messages held, messages needed) of each topic of ``needed`` (see
    :func:`trial_message_counts`) of which ``count(topic)`` says a bag holds fewer.
    """
    return [(topic, got, want) for topic, want in needed.items()
            if (got := count(topic)) < want]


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
