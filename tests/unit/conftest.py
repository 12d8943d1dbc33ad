"""Markers of the unit tests.

The ROS packages' modules (ilc_model.slider etc.) are imported from the colcon overlay
(ros_ws/install, sourced by scripts/ros_env.sh; `make unit` / `make test` build it first),
ilc_motion from the venv (installed editable, pyproject.toml).
"""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        'markers', 'slow: longer numerical check (runs by default; deselect with -m "not slow")')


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
