"""Absolute sample deadlines on the monotonic clock (pure Python, no rclpy).

The one home of the wall-clock loops' timing (jtc_sim's update thread, slider_sim's
``clock_mode: wall_clock``): sample n is due at t0 + n·dt; a loop sleeps to that
absolute time (no drift accumulates from the time the work takes), then reads how
late it woke. A dedicated thread rather than an rclpy timer: a timer fires from the
executor, behind whatever callbacks (commands, trial/start) are queued in it, and
re-arms relative to its last call; the thread only contends for the GIL.
"""
from __future__ import annotations

import threading
import time

__all__ = ['SampleClock']


class SampleClock:
    """Deadlines t0 + n·dt [ns] of the monotonic clock.

    Args:
        dt_ns: sample time [ns], > 0.
        start_ns: t0 [ns] (default: now).
    """

    def __init__(self, dt_ns: int, start_ns: int | None = None) -> None:
        if dt_ns <= 0:
            raise ValueError(f'dt_ns must be > 0, got {dt_ns}')
        self.dt_ns = int(dt_ns)
        self.start_ns = time.monotonic_ns() if start_ns is None else int(start_ns)

    def due_ns(self, n: int) -> int:
        """When sample n is due [ns]."""
        return self.start_ns + n * self.dt_ns

    def sleep_until(self, n: int, stop: threading.Event | None = None) -> int:
        """Sleep until sample n is due (or ``stop`` is set); returns the wake-up time
        [ns] (>= the deadline unless stopped).
        """
        target = self.due_ns(n)
        wait = target - time.monotonic_ns()
        if wait > 0:
            if stop is None:
                time.sleep(wait / 1e9)
            else:
                stop.wait(wait / 1e9)
        return time.monotonic_ns()

    def sample_at(self, now_ns: int) -> int:
        """The latest sample due at ``now_ns`` [ns]."""
        return (now_ns - self.start_ns) // self.dt_ns
