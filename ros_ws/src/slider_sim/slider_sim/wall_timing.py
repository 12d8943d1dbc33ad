"""The record of one wall-clock trial of slider_sim (``clock_mode: wall_clock``): when
each state n went out and each command n came [ns, monotonic clock], the held command
(zero-order hold: the newest sample's, older ones only counted), the trial's sample
clock, and the ``slider/command_timing`` messages it ends in. No rclpy; the node holds
the lock around every call.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable

from ilc_interfaces.msg import CommandTiming

from ilc_motion_common.command_timing import NOT_ARRIVED, classify_commands

from .sample_clock import SampleClock

__all__ = ['WallTrial', 'WallClockLoop']

_NS_PER_S = 1_000_000_000


class WallTrial:
    """One wall-clock trial's timing record (``gen`` counts the trials: a new start
    abandons the running one).
    """

    def __init__(self, zero: list[float]) -> None:
        self._zero = zero
        self.gen = 0                        # trial generation (a new start abandons)
        self.clock: SampleClock | None = None
        self.closed = True                  # the current trial's timing is published
        self.sent: list[int] = []           # per sample: when state n was published [ns]
        self.arrival: list[int] = []        # per sample: when command n came [ns]
        self.held = zero                    # held motor currents [A] (zero-order hold)
        self.held_n = -1                    # sample of the held command

    def begin(self, n_samples: int) -> None:
        """A new trial of N samples: nothing sent or arrived, zero current held."""
        self.gen += 1
        self.closed = False
        self.clock = None
        self.sent = [0] * n_samples
        self.arrival = [NOT_ARRIVED] * n_samples
        self.held, self.held_n = self._zero, -1

    def arrived(self, m: int, now_ns: int, currents: list[float]) -> bool:
        """Command m came at ``now_ns``; False for a second one (a duplicate, not held)."""
        if self.arrival[m] != NOT_ARRIVED:
            return False
        self.arrival[m] = now_ns
        if m > self.held_n:   # the newest command is held; older ones only counted
            self.held, self.held_n = currents, m
        return True

    def start_clock(self, dt_ns: int, now_ns: int) -> bool:
        """Command 0 came at ``now_ns``: the trial's clock starts (False: it runs already)."""
        if self.clock is not None:
            return False
        self.clock = SampleClock(dt_ns, now_ns)
        return True

    @staticmethod
    def announce(trial: int, dt_ns: int, n_samples: int) -> CommandTiming:
        """The trial/start's CommandTiming (``complete`` false)."""
        return CommandTiming(trial=trial, complete=False, dt_s=dt_ns / 1e9, samples=n_samples)

    def close(self, trial: int, dt_ns: int, n_samples: int, duplicates: int,
              wake_late_ns: int) -> tuple[CommandTiming, Any]:
        """The trial's timing closes: its CommandTiming (stamped N·dt) and the counts."""
        assert self.clock is not None
        self.closed = True
        timing = classify_commands(self.clock.start_ns, dt_ns, self.sent, self.arrival)
        sec, nsec = divmod(n_samples * dt_ns, _NS_PER_S)
        msg = CommandTiming(
            trial=trial, complete=True, dt_s=dt_ns / 1e9, samples=n_samples,
            commands_on_time=timing.commands_on_time, commands_late=timing.commands_late,
            commands_missing=timing.commands_missing,
            commands_duplicate=duplicates,
            latency_p50_s=timing.latency_p50_s, latency_p99_s=timing.latency_p99_s,
            latency_max_s=timing.latency_max_s, wake_late_max_s=wake_late_ns / 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        return msg, timing


class WallClockLoop:
    """The thread of the wall-clock trials: once ``go`` is set (command 0 came) it calls
    ``advance(gen, n)`` at t0 + n·dt for n = 1..N (False: the trial was replaced, stop),
    then, when command N−1 came (``last_in``) or ``grace_ns`` after sample N was due,
    ``close(gen, wake_late_ns)``. ``trial()`` gives (gen, clock, N) of the trial to run;
    ``on_error`` gets an exception that stopped the loop.
    """

    def __init__(self, grace_ns: int, trial: Callable[[], tuple[int, SampleClock | None, int]],
                 advance: Callable[[int, int], bool], close: Callable[[int, int], None],
                 on_error: Callable[[Exception], None]) -> None:
        self._grace_ns = grace_ns
        self._trial, self._advance, self._close, self._on_error = trial, advance, close, on_error
        self.go = threading.Event()         # command 0 came: the trial's clock runs
        self.last_in = threading.Event()    # command N−1 came
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='slider-wall-clock',
                                        daemon=True)
        self._thread.start()

    def shutdown(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (waits up to ``timeout_s``)."""
        self.stop.set()
        self._thread.join(timeout=timeout_s)

    def _loop(self) -> None:
        """One sample every dt from command 0 on, then the trial's timing."""
        try:
            while not self.stop.is_set():
                if not self.go.wait(0.1):
                    continue
                self.go.clear()
                gen, clock, n_samples = self._trial()
                if clock is not None:
                    self._run(gen, clock, n_samples)
        except Exception as exc:  # pragma: no cover - surfaced in the log
            if not self.stop.is_set():
                self._on_error(exc)

    def _run(self, gen: int, clock: SampleClock, n_samples: int) -> None:
        wake_late = 0
        for n in range(1, n_samples + 1):
            now = clock.sleep_until(n, self.stop)
            if self.stop.is_set():
                return
            wake_late = max(wake_late, now - clock.due_ns(n))
            if not self._advance(gen, n):
                return  # replaced by a new trial/start
        close_ns = clock.due_ns(n_samples) + self._grace_ns
        self.last_in.wait(max(0.0, (close_ns - time.monotonic_ns()) / 1e9))
        self._close(gen, wake_late)
