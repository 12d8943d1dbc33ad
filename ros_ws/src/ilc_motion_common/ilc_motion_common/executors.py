"""Executor choice for the lockstep hot path."""
from __future__ import annotations

from typing import Optional

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor


def fast_executor(context: Optional[rclpy.Context] = None) -> Executor:
    """``rclpy.experimental.EventsExecutor`` (≈1.5× the round trips/s of the
    SingleThreadedExecutor here), or a SingleThreadedExecutor when unavailable.

    Note: EventsExecutor ``spin_until_future_complete`` without a timeout can hang;
    always pass ``timeout_sec``.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until_shutdown(executor: Executor, context: Optional[rclpy.Context] = None,
                        period_s: float = 0.25) -> None:
    """Spin ``executor`` until ``context`` (default: the global one) shuts down.

    Uses ``spin_once(timeout_sec=period_s)`` in a loop, never the executor's own
    ``spin()``: with rclpy 7.1.6 wheels, ``EventsExecutor.spin()`` was *measured*
    here to busy-loop at ~90 % CPU without ever running a callback, and to ignore
    SIGINT/SIGTERM; ``spin_once`` with a timeout works.
    """
    context = context if context is not None else rclpy.get_default_context()
    while context.ok():
        executor.spin_once(timeout_sec=period_s)
