"""When a repeated log line is due, decided without calling the logger (pure Python).

rclpy's ``throttle_duration_sec`` is decided inside the logger call, after rclpy has
looked up the caller (its frame, then ``os.path.realpath`` of its file) on every call:
that look-up, not the message, is what a flood of refused messages costs a node. A
:class:`Throttle` counts first and lets the caller build and log a line only when one
is due.
"""
from __future__ import annotations

import time
from typing import Callable


class Throttle:
    """Due the first ``burst`` times, then at most once every ``period_s`` [s];
    :attr:`calls` counts every call, :attr:`skipped` those not logged since the last
    line that was.
    """

    def __init__(self, period_s: float = 1.0, burst: int = 1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.period_s = float(period_s)
        self.burst = int(burst)
        self._clock = clock
        self._next = -float('inf')
        self.calls = 0
        self.skipped = 0

    def due(self) -> bool:
        """Count one call; True when its line should be logged."""
        self.calls += 1
        now = self._clock()
        if self.calls > self.burst and now < self._next:
            self.skipped += 1
            return False
        self._next = now + self.period_s
        self.skipped = 0
        return True
