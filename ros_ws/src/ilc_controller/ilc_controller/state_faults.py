"""The states a trial did not expect, counted and put in words for the log (pure
Python, no rclpy; rules in :mod:`ilc_motion_common.lockstep`):
:class:`ilc_controller.trial_controller.TrialController` classifies each state and
reports the unexpected ones to its :class:`FaultLog`.
"""
from __future__ import annotations

from typing import Sequence

from ilc_motion_common.lockstep import LockstepCounters

from .trial_record import StateFault

__all__ = ['FAULTS_LOGGED_AT_ONCE', 'FaultLog']

#: Different bad-state faults logged at once per trial; repeats and more are throttled.
FAULTS_LOGGED_AT_ONCE = 10


class FaultLog:
    """One trial's unexpected states: counted in ``counters`` (``LockstepCounters``)
    and queued in ``faults`` (:class:`StateFault`, oldest first; the caller logs and
    clears them). Duplicates and stale states are warnings, the others errors.
    """

    def __init__(self) -> None:
        self.counters = LockstepCounters()
        self.faults: list[StateFault] = []
        self._logged: set[str] = set()

    def reset(self) -> None:
        """A new trial: the counts at zero, nothing queued."""
        self.counters.reset()
        self.faults.clear()
        self._logged.clear()

    def bad(self, trial: int, n: int, what: str) -> None:
        """A bad state while expecting state n (``what``: why): not answered."""
        c = self.counters
        c.bad += 1
        text = (f'trial {trial} sample {n}: bad state ({what}): not answered, not '
                f'stored ({c.bad} bad states this trial); waiting for a good state {n}')
        # Each different fault is logged at once (the first few per trial), repeats of a
        # flood are throttled; the count in the trial data label is always exact.
        logged = self._logged
        first = what not in logged and len(logged) < FAULTS_LOGGED_AT_ONCE
        if first:
            logged.add(what)
        self.faults.append(StateFault('bad', text, throttle=not first))

    def conflict(self, trial: int, m: int, position: Sequence[float],
                 previous: list[float]) -> None:
        """A second state m with other values than the one answered (``previous``
        positions [m]): bad, and the trial invalid.
        """
        c = self.counters
        c.bad += 1
        c.conflicts += 1
        self.faults.append(StateFault('conflict', (
            f'trial {trial}: a second state {m} with different values '
            f'(position {list(position)} vs '
            f'{previous[0] if len(previous) == 1 else previous}'
            ' m): is a second plant publishing? Not answered; the trial is marked '
            'invalid')))

    def duplicate(self, trial: int, m: int) -> None:
        """A repeat of state m, the one just answered (answered again)."""
        c = self.counters
        c.dup += 1
        if m > 0:  # a resend of state 0 is part of the start-up handshake
            self.faults.append(StateFault('duplicate', (
                f'trial {trial}: duplicate state {m} answered again with the '
                f'same command ({c.dup} duplicates this trial)'), throttle=True))

    def stale(self, trial: int, m: int, stamp_ns: int, n: int) -> None:
        """State m (stamped ``stamp_ns`` [ns]) before state n, or after the trial."""
        c = self.counters
        c.stale += 1
        self.faults.append(StateFault('stale', (
            f'trial {trial}: stale state {m} ({stamp_ns / 1e9:.6f} s) ignored, '
            f'expected state {n}; {c.stale} stale this trial'), throttle=True))

    def lost(self, trial: int, n: int, m: int) -> None:
        """States n .. m−1 never arrived (state m did)."""
        c = self.counters
        c.lost += m - n
        self.faults.append(StateFault('lost', (
            f'trial {trial}: state {m} arrived while expecting {n}: {m - n} state(s) '
            f'lost ({c.lost} this trial); samples {n}..{m - 1} are NaN and the trial will be '
            'published with valid=0 (not learned)')))
