"""The set-up every package's ``test/conftest.py`` imports (``from ilc_testing.pytest_setup
import *``): the markers of the suite, the check that rclpy and the built workspace import
(:mod:`ilc_testing.suite_guard`), and DDS discovery kept on this
machine whatever the caller's shell says (set when a conftest imports this module, before
any test starts a node), and the installed packages imported, not their sources.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from .suite_guard import (check_ros_modules, pytest_make_collect_report,  # noqa: F401
                          pytest_runtest_makereport, pytest_terminal_summary)

__all__ = ['pytest_configure', 'pytest_make_collect_report', 'pytest_runtest_makereport',
           'pytest_terminal_summary']

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)

# colcon test runs ``python -m pytest`` in the package's source folder, which puts that
# folder first on sys.path: the tests would import the package's source instead of what
# colcon installed (and what the node processes run).
if (Path.cwd() / 'package.xml').is_file():
    sys.path[:] = [p for p in sys.path if p not in ('', os.getcwd())]


def pytest_configure(config: pytest.Config) -> None:
    check_ros_modules()
    config.addinivalue_line(
        'markers', 'slow: longer numerical check (runs by default; deselect with -m "not slow")')
