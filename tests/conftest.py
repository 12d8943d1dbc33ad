"""Shared fixtures: a private ROS domain per test, node processes, a test node.

The run stops at once when rclpy or the built workspace (``ilc_interfaces``) cannot be
imported, and any ``pytest.importorskip`` that fails is a failure, not a skip: a suite
that passes while skipping the ROS side tests almost nothing. ``ILC_PURE_ONLY=1`` opts
out, to develop the pure packages alone: those imports then skip, counted with their
reason at the end of the run.
"""
from __future__ import annotations

import importlib.util
import os
import sys
import threading
from pathlib import Path
from types import ModuleType
from typing import Callable, Iterator

import pytest

# Discovery stays on this machine, whatever the caller's shell says.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
# One BLAS thread, as run_experiment.py sets it (the in-process orchestrators of the
# tests and the node processes they start inherit it); before numpy is imported.
from ilc_motion.blas_threads import one_blas_thread  # noqa: E402

one_blas_thread()


#: ILC_PURE_ONLY=1 (any value but empty or 0): missing ROS modules skip, not fail.
PURE_ONLY = os.environ.get('ILC_PURE_ONLY', '') not in ('', '0')
#: what the ROS side of the suite needs: rclpy, and the messages the colcon build makes
ROS_MODULES = ('rclpy', 'ilc_interfaces.msg')
_IMPORT_SKIP = 'could not import'   # the reason pytest.importorskip skips with
_ros_missing: list[str] = []        # why the ROS side cannot run (pytest_configure)


def pytest_configure(config: pytest.Config) -> None:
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
def pytest_make_collect_report(collector: pytest.Collector) -> Iterator[None]:
    outcome = yield
    _missing_modules_outcome(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    _missing_modules_outcome(outcome.get_result())


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """With ILC_PURE_ONLY: how many tests and modules were skipped for a missing module."""
    if not PURE_ONLY:
        return
    skipped = [r for r in terminalreporter.stats.get('skipped', [])
               if isinstance(r.longrepr, tuple) and _IMPORT_SKIP in str(r.longrepr[2])]
    why = f' ({_ros_missing[0]})' if _ros_missing else ''
    terminalreporter.write_line(
        f'ILC_PURE_ONLY=1: {len(skipped)} test(s) or module(s) skipped for a missing '
        f'module{why}; not a full run', yellow=True, bold=True)


def _load_script(name: str, folder: Path = SCRIPTS) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, folder / f'{name}.py')
    assert spec is not None and spec.loader is not None, f'no script {name}.py in {folder}'
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module   # dataclasses in the script look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='session')
def load_script() -> Callable[[str], ModuleType]:
    """``load_script('learn_from_bag')``: scripts/<name>.py as a module (``load_script(
    'law_table', folder)``: folder/<name>.py). The scripts are commands, not part
    of the installed package ilc_motion, so tests load them by path.
    """
    return _load_script


@pytest.fixture
def domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID reserved for this test alone."""
    from ilc_motion.launcher import DomainLease
    with DomainLease() as lease:
        yield lease.domain_id


@pytest.fixture
def launch_node(domain_id: int, tmp_path: Path) -> Iterator[Callable]:
    """``launch_node(NodeSpec) -> NodeProcess``: start a node in the test's domain;
    every node started is stopped (SIGINT, then harder) at the end of the test.
    """
    from ilc_motion.launcher import NodeProcess
    started: list[NodeProcess] = []

    def _launch(spec) -> NodeProcess:
        proc = NodeProcess(spec, domain_id, tmp_path / 'logs').start()
        started.append(proc)
        return proc

    yield _launch
    for proc in reversed(started):
        proc.stop(timeout_s=5.0)


@pytest.fixture
def ros_node(domain_id: int) -> Iterator:
    """An rclpy node in the test's domain, spun by a background executor thread."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('test_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        thread.join(timeout=2.0)
