"""The set-up every package's ``test/conftest.py`` imports (``from ilc_testing.pytest_setup
import pytest_configure``): the markers of the suite, and DDS discovery kept on this
machine whatever the caller's shell says (set when a conftest imports this module, before
any test starts a node).
"""
from __future__ import annotations

import os

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        'markers', 'slow: longer numerical check (runs by default; deselect with -m "not slow")')
