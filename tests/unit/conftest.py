"""Markers of the unit tests.

The ROS packages' modules (slider_sim.plant etc.) are imported from the colcon overlay
(ros_ws/install, sourced by scripts/ros_env.sh; `make unit` / `make test` build it first),
ilc_motion from the venv (installed editable, pyproject.toml).
"""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        'markers', 'slow: longer numerical check (runs by default; deselect with -m "not slow")')
