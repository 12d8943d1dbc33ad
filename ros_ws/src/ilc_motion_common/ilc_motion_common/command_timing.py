"""Command timing of a wall-clock trial: the counting rules and the learning threshold.

Pure Python / numpy (no rclpy). slider_sim in ``clock_mode: wall_clock`` integrates
sample n → n+1 at the absolute time t0 + (n+1)·dt whether or not command n has come
(it holds the latest command it has), so every command of a trial is one of:

- **on time**: arrived before sample n+1 was due, or at most the jitter tolerance
  after (arrival < t0 + (n+1)·dt + tolerance; :data:`LATE_TOLERANCE_SAMPLES` samples
  by default): a command a few µs late makes the plant hold the previous one for one
  sample, which is jitter, not a stall;
- **late** (a stall): arrived after that, but before the trial's timing closed (it was
  counted and, if it was the newest command, held from then on; never applied
  retroactively to the samples already integrated): the plant ran more than one
  extra sample on a held command;
- **missing**: had not arrived when the timing closed (command N−1 received, or
  ``grace`` after sample N was due, whichever comes first).

The latency of command n is its arrival time minus the time state n was published
[s] (missing commands have none). p50 / p99 / max over the commands that arrived.

The learner refuses a trial whose (late + missing) / N exceeds its
``max_command_miss_fraction`` (:func:`timing_refusal`): with the tolerance, a latency
rule on the commands' lateness past their deadline, the fraction above that many
samples (at 1 %: its p99 must stay within the tolerance), so stalls are counted and
jitter is not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ['NOT_ARRIVED', 'CommandTiming', 'classify_commands', 'timing_refusal',
           'timing_from_msg', 'DEFAULT_MAX_MISS_FRACTION', 'LATE_TOLERANCE_SAMPLES']

#: Arrival time of a command that never came (any negative value means the same).
NOT_ARRIVED = -1

#: A command this many samples past its deadline still counts on time (jitter).
LATE_TOLERANCE_SAMPLES = 1.0

#: Default learner threshold: at most 1 % of a trial's commands late or missing.
DEFAULT_MAX_MISS_FRACTION = 0.01


@dataclass(frozen=True)
class CommandTiming:
    """Counts and latency percentiles of one wall-clock trial (N commands).

    Field names as ``ilc_interfaces/CommandTiming`` (and ``LockstepHealth``'s
    timing fields); latencies [s], NaN when no command arrived.
    """

    samples: int
    commands_on_time: int
    commands_late: int
    commands_missing: int
    latency_p50_s: float = math.nan
    latency_p99_s: float = math.nan
    latency_max_s: float = math.nan

    @property
    def miss_fraction(self) -> float:
        """(late + missing) / N (0 for an empty trial)."""
        if self.samples <= 0:
            return 0.0
        return (self.commands_late + self.commands_missing) / self.samples

    def summary(self) -> str:
        """One line for the log."""
        return (f'{self.commands_on_time} on time, {self.commands_late} late, '
                f'{self.commands_missing} missing of {self.samples}; latency p50 '
                f'{self.latency_p50_s * 1e3:.3f} ms, p99 {self.latency_p99_s * 1e3:.3f} ms, '
                f'max {self.latency_max_s * 1e3:.3f} ms')


def timing_from_msg(msg: Any) -> CommandTiming:
    """The counts of an ``ilc_interfaces/CommandTiming`` message (rclpy or rosbags;
    anything with its fields).
    """
    return CommandTiming(int(msg.samples), int(msg.commands_on_time), int(msg.commands_late),
                         int(msg.commands_missing), float(msg.latency_p50_s),
                         float(msg.latency_p99_s), float(msg.latency_max_s))


def classify_commands(start_ns: int, dt_ns: int, state_sent_ns: Sequence[int],
                      arrival_ns: Sequence[int],
                      tolerance_ns: int | None = None) -> CommandTiming:
    """Count on-time / late / missing commands and their latencies.

    Args:
        start_ns: t0 [ns], the time sample 0 counts from (sample n is due at
            t0 + n·dt, monotonic clock).
        dt_ns: sample time [ns], > 0.
        state_sent_ns: per sample n < N, when state n was published [ns].
        arrival_ns: per sample n < N, when command n first arrived [ns];
            negative (:data:`NOT_ARRIVED`) = it never did (before the timing closed).
        tolerance_ns: how long after its deadline a command still counts on time [ns]
            (default :data:`LATE_TOLERANCE_SAMPLES` · dt).

    Returns:
        The trial's :class:`CommandTiming`; on_time + late + missing = N.
    """
    if dt_ns <= 0:
        raise ValueError(f'dt_ns must be > 0, got {dt_ns}')
    sent = np.asarray(state_sent_ns, dtype=np.int64)
    arrival = np.asarray(arrival_ns, dtype=np.int64)
    if sent.shape != arrival.shape or sent.ndim != 1:
        raise ValueError(f'state_sent_ns {sent.shape} and arrival_ns {arrival.shape} must '
                         'be 1-D of the same length N')
    n = arrival.size
    if tolerance_ns is None:
        tolerance_ns = int(round(LATE_TOLERANCE_SAMPLES * dt_ns))
    deadline = start_ns + (np.arange(n, dtype=np.int64) + 1) * dt_ns + tolerance_ns
    came = arrival >= 0
    on_time = came & (arrival < deadline)
    latency = (arrival[came] - sent[came]) * 1e-9
    if latency.size:
        p50, p99 = (float(x) for x in np.percentile(latency, [50.0, 99.0]))
        peak = float(latency.max())
    else:
        p50 = p99 = peak = math.nan
    return CommandTiming(n, int(on_time.sum()), int((came & ~on_time).sum()),
                         int((~came).sum()), p50, p99, peak)


def timing_refusal(timing: CommandTiming, max_miss_fraction: float) -> str | None:
    """Why a trial must not be learned from (None: its timing is good enough).

    Refused when (late + missing) / N > ``max_miss_fraction``: the plant then ran a
    noticeable part of the trial on held (old) commands, so the recorded u is not
    the input the plant saw sample by sample.
    """
    fraction = timing.miss_fraction
    if fraction > max_miss_fraction:
        return (f'{timing.commands_late} late + {timing.commands_missing} missing of '
                f'{timing.samples} commands ({100 * fraction:.2f} %) exceed '
                f'max_command_miss_fraction {100 * max_miss_fraction:.2f} %')
    return None
