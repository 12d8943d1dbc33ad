"""Make the pure maths modules importable without a colcon build.

The package directories under ros_ws/src go first on sys.path, so
``import slider_sim.plant`` etc. finds the sources (the packages' __init__.py
files import nothing, so rclpy is not needed). ilc_motion_common (shared codecs)
is added too, when present.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parents[2]
for _pkg in ('slider_sim', 'trajectory_server', 'ilc_controller', 'ilc_motion_common',
             'ilc_composition'):
    _path = str(_ROOT / 'ros_ws' / 'src' / _pkg)
    if Path(_path).is_dir() and _path not in sys.path:
        sys.path.insert(0, _path)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        'markers', 'slow: longer numerical check (runs by default; deselect with -m "not slow")')
