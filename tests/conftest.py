"""Shared fixtures: a private ROS domain per test, node processes, a test node."""
from __future__ import annotations

import importlib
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
