"""A missing rclpy or an unbuilt workspace fails the test run, not a skip.

A suite that passes while skipping the ROS side tests almost nothing, so under ``make
test`` (and CI) the run stops at once when rclpy or the built messages
(``ilc_interfaces``) cannot be imported, and any ``pytest.importorskip`` that fails is a
failure. ``ILC_PURE_ONLY=1`` opts out, to develop the pure packages alone: those imports
then skip, counted with their reason at the end of the run. The hooks are re-exported
by :mod:`ilc_testing.pytest_setup`, which every package's ``test/conftest.py`` imports.
"""
from __future__ import annotations

import importlib
import os
from typing import Any, Iterator

import pytest

_SUMMARY_DONE = pytest.StashKey[bool]()

#: ILC_PURE_ONLY=1 (any value but empty or 0): missing ROS modules skip, not fail.
PURE_ONLY = os.environ.get('ILC_PURE_ONLY', '') not in ('', '0')
#: what the ROS side of the suite needs: rclpy, and the messages the colcon build makes
ROS_MODULES = ('rclpy', 'ilc_interfaces.msg')
_IMPORT_SKIP = 'could not import'   # the reason pytest.importorskip skips with
_ros_missing: list[str] = []        # why the ROS side cannot run (pytest_configure)


def check_ros_modules() -> None:
    """Stop the run (one message) if a module of :data:`ROS_MODULES` cannot be imported,
    unless ILC_PURE_ONLY is set.
    """
    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except Exception as exc:   # ImportError, or a broken library under it
            _ros_missing.append(f'{name}: {type(exc).__name__}: {exc}')
            break
    if _ros_missing and not PURE_ONLY:
        raise pytest.UsageError(
            f'cannot import {_ros_missing[0]}. The ROS tests would be skipped: build the '
            'workspace (make build) and run through scripts/ros_env.sh (make test does); '
            'to test the pure packages alone, set ILC_PURE_ONLY=1.')


def _missing_modules_outcome(report: pytest.CollectReport | pytest.TestReport) -> None:
    """Without ILC_PURE_ONLY, turn a skip of ``pytest.importorskip`` into a failure; with
    it, turn an error that is a ROS module not found (a plain ``import rclpy``) into a skip.
    """
    if PURE_ONLY and report.failed:
        text = str(report.longrepr)
        for root in {m.split('.')[0] for m in ROS_MODULES}:
            if f"No module named '{root}" in text:
                report.outcome = 'skipped'
                report.longrepr = (str(report.fspath), 0,
                                   f"{_IMPORT_SKIP} '{root}' (ILC_PURE_ONLY=1)")
                return
    if PURE_ONLY or not report.skipped or not isinstance(report.longrepr, tuple):
        return
    reason = str(report.longrepr[2])
    if _IMPORT_SKIP in reason:
        report.outcome = 'failed'
        report.longrepr = (f'{reason} (a missing module fails the run; ILC_PURE_ONLY=1 '
                           'skips instead)')


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Iterator[Any]:
    outcome: Any = yield
    _missing_modules_outcome(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item,
                              call: pytest.CallInfo[None]) -> Iterator[Any]:
    outcome: Any = yield
    _missing_modules_outcome(outcome.get_result())


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int,
                            config: pytest.Config) -> None:
    """With ILC_PURE_ONLY: how many tests and modules were skipped for a missing module
    (once, though every package's conftest registers this hook).
    """
    if not PURE_ONLY or config.stash.get(_SUMMARY_DONE, False):
        return
    config.stash[_SUMMARY_DONE] = True
    skipped = [r for r in terminalreporter.stats.get('skipped', [])
               if isinstance(r.longrepr, tuple) and _IMPORT_SKIP in str(r.longrepr[2])]
    why = f' ({_ros_missing[0]})' if _ros_missing else ''
    terminalreporter.write_line(
        f'ILC_PURE_ONLY=1: {len(skipped)} test(s) or module(s) skipped for a missing '
        f'module{why}; not a full run', yellow=True, bold=True)
