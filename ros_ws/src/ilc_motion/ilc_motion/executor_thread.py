"""Spin an rclpy executor in a thread of its own (:class:`ExecutorThread`), e.g. the
orchestrator's, which serves the bag recorder's services.
"""
from __future__ import annotations

import threading
from typing import Any

__all__ = ['ExecutorThread', 'make_executor']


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
