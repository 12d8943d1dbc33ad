"""ilc_testing.suite_guard (every package's conftest): with rclpy hidden, the suite stops
with one message (not a suite of skips); with ILC_PURE_ONLY=1 the ROS tests skip, counted
at the end.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
#: a test module whose first line is ``pytest.importorskip('rclpy')``, and a pure one
ROS_TEST = 'ros_ws/src/ilc_motion_common/test/test_reference_msg.py'
PURE_TEST = 'ros_ws/src/ilc_controller/test/test_pd.py'


def _pytest_without_rclpy(tmp_path: Path, **env: str) -> subprocess.CompletedProcess:
    """Run pytest on :data:`ROS_TEST` and :data:`PURE_TEST`, an unfound ``rclpy`` first
    on the path.
    """
    hidden = tmp_path / 'hidden' / 'rclpy'
    hidden.mkdir(parents=True)
    (hidden / '__init__.py').write_text(
        "raise ModuleNotFoundError(\"No module named 'rclpy'\", name='rclpy')\n")
    environ = {k: v for k, v in os.environ.items() if k != 'ILC_PURE_ONLY'}
    environ['PYTHONPATH'] = os.pathsep.join(
        [str(hidden.parent)] + [p for p in [environ.get('PYTHONPATH')] if p])
    return subprocess.run(
        [sys.executable, '-m', 'pytest', ROS_TEST, PURE_TEST, '-q', '-p', 'no:cacheprovider'],
        cwd=ROOT, env={**environ, **env}, capture_output=True, text=True, timeout=120)


def test_a_missing_rclpy_stops_the_run(tmp_path: Path) -> None:
    run = _pytest_without_rclpy(tmp_path)
    assert run.returncode == 4, run.stdout + run.stderr   # pytest's usage error
    assert 'cannot import rclpy' in run.stderr and 'ILC_PURE_ONLY=1' in run.stderr
    assert 'skipped' not in run.stdout


def test_pure_only_skips_the_ros_tests_and_says_so(tmp_path: Path) -> None:
    run = _pytest_without_rclpy(tmp_path, ILC_PURE_ONLY='1')
    assert run.returncode == 0, run.stdout + run.stderr
    assert ' passed, 1 skipped' in run.stdout
    assert 'ILC_PURE_ONLY=1: 1 test(s) or module(s) skipped' in run.stdout


def test_an_importorskip_that_fails_is_a_failure_unless_pure_only(tmp_path: Path) -> None:
    """A module missing for ``pytest.importorskip`` (ilc_testing.pytest_setup loaded as a
    plugin for a test file outside the packages): failed; with ILC_PURE_ONLY=1 skipped.
    """
    (tmp_path / 'test_missing.py').write_text(
        'import pytest\n\n\ndef test_needs_it():\n'
        "    pytest.importorskip('ilc_no_such_module')\n")
    environ = {k: v for k, v in os.environ.items() if k != 'ILC_PURE_ONLY'}
    runs = [subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'ilc_testing.pytest_setup', 'test_missing.py',
         '-q',
         '-p', 'no:cacheprovider'], cwd=tmp_path, env={**environ, **env},
        capture_output=True, text=True, timeout=120) for env in ({}, {'ILC_PURE_ONLY': '1'})]
    assert runs[0].returncode == 1 and '1 failed' in runs[0].stdout, runs[0].stdout
    assert 'ILC_PURE_ONLY=1 skips instead' in runs[0].stdout
    assert runs[1].returncode == 0 and '1 skipped' in runs[1].stdout, runs[1].stdout
