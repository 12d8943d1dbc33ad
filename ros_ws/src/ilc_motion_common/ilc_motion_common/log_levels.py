"""A pure learner's log lines onto a node's logger (no rclpy import)."""

from __future__ import annotations

from typing import Any

__all__ = ['log_at']


def log_at(logger: Any, level: str, text: str) -> None:
    """``text`` at ``level`` ('error', 'warn', else info) on an rclpy logger (one call
    site per severity: rclpy keys its once / throttle state on the caller).
    """
    if level == 'error':
        logger.error(text)
    elif level == 'warn':
        logger.warning(text)
    else:
        logger.info(text)
