"""jtc_learner's trial sequence (pure numpy, no rclpy): when a trial starts and what is
recorded, learning from the recorded /joint_states, and what comes next.

Trial k: sent at t_send no earlier than trial k−1's release point, it starts at s_k =
max(t_send + ``start_delay_s``, the previous release point + ``settle_s``)
(:func:`trial_window`); /joint_states stamped in [s_k − 10·dt, s_k + (N−1)·dt +
``margin_s``] are kept as raw CDR bytes (:class:`StateRecorder`: the stamp is read from
the bytes, an untagged message refused when the graph key guards the topic), until a
message stamped past the window arrives or ``wait_s`` after its end; they are then
decoded, resampled onto s_k + n·dt and learned from (:func:`learn_trial`, through
:class:`ilc_controller.jtc_trial.JTCLearning`). :class:`Progress` counts trials and
refusals: trial ``iterations`` learned ends the run (done), ``max_refusals`` refusals in
a row give up (failed); a refused trial is sent again.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ilc_controller.jtc_trial import JTCLearning, trial_signals
from ilc_controller.metrics import TrialMetrics
from ilc_controller.resample import (ResampleError, ResampleReport, ResampleSettings,
                                     joint_columns, resample_joint_states)

__all__ = ['TrialWindow', 'trial_window', 'StateRecorder', 'Learned', 'learn_trial',
           'Progress']

#: builtin_interfaces/Time (sec int32, nanosec uint32) right after the 4-byte CDR
#: encapsulation header: the first field of a JointState.
_STAMP = struct.Struct('<iI')
_NS = 1_000_000_000


@dataclass(frozen=True)
class TrialWindow:
    """One trial's times [ns, node clock]: its start, the recording window, its release
    point (send the next trial no earlier) and the earliest start of the next trial.
    """

    start_ns: int
    record_from_ns: int
    record_to_ns: int
    send_after_ns: int
    next_start_ns: int


def trial_window(now_ns: int, earliest_ns: int, n: int, dt_ns: int, last_point_ns: int,
                 start_delay_s: float, margin_s: float, settle_s: float) -> TrialWindow:
    """The window of a trial of ``n`` samples of ``dt_ns`` sent at ``now_ns``, its
    trajectory's last point (the release point) ``last_point_ns`` after its start.
    """
    start = max(now_ns + int(start_delay_s * _NS), earliest_ns)
    release = start + int(last_point_ns)
    return TrialWindow(start, start - 10 * dt_ns, start + (n - 1) * dt_ns + int(margin_s * _NS),
                       release, release + int(settle_s * _NS))


class StateRecorder:
    """The /joint_states of one trial window, as raw CDR bytes.

    Args:
        check: ``check(data)`` False refuses a message (the graph key's tag check;
            None: every message is taken).
    """

    def __init__(self, check: Callable[[bytes], bool] | None = None) -> None:
        self._check = check
        self.window: TrialWindow | None = None
        self.samples: list[tuple[int, bytes]] = []   # (stamp [ns], message bytes)
        self.refused = 0        # untagged messages in the window
        self.latest_ns = 0      # latest stamp seen [ns]

    @property
    def recording(self) -> bool:
        return self.window is not None

    def begin(self, window: TrialWindow) -> None:
        """Record the trial of ``window`` (what was recorded before is dropped)."""
        self.window, self.samples, self.refused, self.latest_ns = window, [], 0, 0

    def offer(self, data: bytes) -> bool:
        """Keep ``data`` if it is stamped in the window; False: refused by ``check``."""
        w = self.window
        if w is None or len(data) < 12:
            return True
        sec, nsec = _STAMP.unpack_from(data, 4)
        t = sec * _NS + nsec
        self.latest_ns = max(self.latest_ns, t)
        if not w.record_from_ns <= t <= w.record_to_ns:
            return True
        if self._check is not None and not self._check(data):
            self.refused += 1
            return False
        self.samples.append((t, bytes(data)))
        return True

    def due(self, now_ns: int, wait_s: float) -> bool:
        """True once the window is complete (a sample stamped past it) or ``wait_s`` [s]
        past its end: the recording stops.
        """
        w = self.window
        if w is None:
            return False
        if self.latest_ns >= w.record_to_ns or now_ns > w.record_to_ns + int(wait_s * _NS):
            self.window = None
            return True
        return False

    def refused_text(self) -> str:
        """Why there are no samples, when untagged ones were refused ('' otherwise)."""
        if not self.refused:
            return ''
        return (f'; {self.refused} refused as not tagged with the graph key '
                '(real_driver is false: see docs/REAL_DRIVER.md)')


@dataclass(frozen=True)
class Learned:
    """A trial learned from: Δu_{k+1} [N] (n_joints, N), its figures over all joints and
    per joint, and how its /joint_states looked.
    """

    next_delta_u: np.ndarray
    metrics: TrialMetrics
    per_joint: list[TrialMetrics]
    report: ResampleReport

    def describe(self, k: int, names: Sequence[str]) -> str:
        """The log line of trial ``k``."""
        m = self.metrics
        joints = (' (' + ', '.join(f'{j} {p.max_abs_error_m:.3e}'
                                   for j, p in zip(names, self.per_joint)) + ')'
                  if len(self.per_joint) > 1 else '')
        return (f'trial {k}: max|e| {m.max_abs_error_m:.3e} m{joints}, rms '
                f'{m.rms_error_m:.3e} m; joint_states: {self.report.describe()}')


def learn_trial(learning: JTCLearning, names: Sequence[str], r: np.ndarray, rd: np.ndarray,
                dt: float, recorder: StateRecorder, start_ns: int,
                decode: Callable[[bytes], Any], delta_u: np.ndarray,
                settings: ResampleSettings) -> Learned:
    """Learn from the recorded trial (reference r [m], ṙ [m/s] (n_joints, N), sample time
    ``dt`` [s], started at ``start_ns``, Δu_k [N] applied); ``decode(bytes)`` gives a
    JointState (name, position, velocity). ValueError (ResampleError) says why not.
    """
    samples = recorder.samples
    if len(samples) < 2:
        raise ResampleError(f'{len(samples)} joint_states samples in the trial window (is '
                            'the controller running?)' + recorder.refused_text())
    msgs = [decode(data) for _, data in samples]
    pos, vel = joint_columns([m.name for m in msgs], [m.position for m in msgs],
                             [m.velocity for m in msgs], names)
    stamps = np.array([t for t, _ in samples], dtype=np.int64)
    grid = np.arange(np.shape(r)[-1]) * dt
    # Relative to the start (ns -> s keeps the sub-microsecond digits).
    res = resample_joint_states((stamps - start_ns) * 1e-9, names, pos, vel, grid, names,
                                settings)
    signals = trial_signals(r, rd, res, delta_u, dt)
    next_du, metrics, per_joint = learning.update(delta_u, signals, res.filled)
    return Learned(next_du, metrics, per_joint, res.report)


@dataclass
class Progress:
    """The run so far: the next trial k, refusals in a row and the reason of the last,
    and the last trial learned from (-1 = none) with its figures.
    """

    iterations: int
    max_refusals: int
    k: int = 0
    refusals: int = 0
    reason: str = ''
    last_trial: int = -1
    last: Learned | None = None

    def learned(self, k: int, out: Learned) -> bool:
        """Trial ``k`` learned from; True: it was the last (the run is done)."""
        self.refusals, self.reason, self.last_trial, self.last = 0, '', k, out
        if k >= self.iterations:
            return True
        self.k = k + 1
        return False

    def refused(self, k: int, reason: str) -> bool:
        """Trial ``k`` refused (it is sent again); True: give up (max_refusals in a row)."""
        self.refusals += 1
        self.reason = reason
        return self.refusals >= self.max_refusals

    def status_fields(self, names: Sequence[str]) -> dict[str, Any]:
        """The JtcLearnerStatus fields of the run (all but state, event and header)."""
        rep = self.last.report if self.last is not None else ResampleReport()
        peaks = [m.max_abs_error_m for m in self.last.per_joint] if self.last else []
        return dict(
            next_trial=self.k, iterations=self.iterations, refusals=self.refusals,
            reason=self.reason, joint_names=list(names), last_trial=self.last_trial,
            last_max_abs_error_m=float(self.last.metrics.max_abs_error_m
                                       if self.last else math.nan),
            # NaN per joint = none yet: never an empty float64[] (rosbags 0.11.9
            # cannot decode an empty float64 sequence as Fast-CDR writes it)
            last_max_abs_error_per_joint_m=[float(x) for x in peaks] or [math.nan] * len(names),
            samples=rep.samples, duplicates=rep.duplicates, late_spacings=rep.late_spacings,
            spacing_mean_s=rep.period_mean_s, spacing_std_s=rep.period_std_s,
            spacing_p99_s=rep.period_p99_s, spacing_max_s=rep.period_max_s,
            missing_head_s=rep.missing_head_s, missing_tail_s=rep.missing_tail_s)
