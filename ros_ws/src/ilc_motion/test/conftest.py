"""The fixtures of ilc_motion's tests (test/ and test/integration/): a private ROS domain
per test, node processes, a test node, nodes in a private rclpy context, the tools.

They need ilc_motion.launcher (the domain lease, the node processes), so the tests that
use them live here; the set-up common to every package is ilc_testing.pytest_setup.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
from pathlib import Path
from types import ModuleType
from typing import Callable, Iterator

import pytest

# Markers and localhost discovery (set on import), as every package's tests have them.
from ilc_testing.pytest_setup import *  # noqa: F401,F403

SCRIPTS = Path(__file__).resolve().parents[4] / 'scripts'
# One BLAS thread, as run_experiment.py sets it (the in-process orchestrators of the
# tests and the node processes they start inherit it); before numpy is imported.
from ilc_motion.blas_threads import one_blas_thread  # noqa: E402

one_blas_thread()


def _load_script(name: str, folder: Path = SCRIPTS) -> ModuleType:
    if folder == SCRIPTS and importlib.util.find_spec(f'ilc_motion.{name}') is not None:
        return importlib.import_module(f'ilc_motion.{name}')   # a tool of the package
    spec = importlib.util.spec_from_file_location(name, folder / f'{name}.py')
    assert spec is not None and spec.loader is not None, f'no script {name}.py in {folder}'
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module   # dataclasses in the script look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='session')
def load_script() -> Callable[[str], ModuleType]:
    """``load_script('learn_from_bag')``: the tool's module ``ilc_motion.learn_from_bag``
    (scripts/<name>.py is its wrapper); a script of scripts/ that is no tool of the
    package (``fix_wheel_cmake_paths``), or ``load_script('law_table', folder)``
    (folder/<name>.py), is loaded by path.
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


@pytest.fixture
def make_in_context(domain_id):
    """``make_in_context(factory, **overrides)``: ``factory(context=…,
    parameter_overrides=…)`` (a Node class or function) in a private rclpy context of
    the test's domain, with the overrides as parameters; destroyed at the end.
    """
    import rclpy
    from rclpy.parameter import Parameter
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes = []

    def make(factory, **overrides):
        params = [Parameter(name, value=value) for name, value in overrides.items()]
        node = factory(context=context, parameter_overrides=params)
        nodes.append(node)
        return node
    yield make
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)
