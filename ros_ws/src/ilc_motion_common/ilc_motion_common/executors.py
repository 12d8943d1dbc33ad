"""Executor choice for the lockstep hot path, and the common main() of the nodes."""
from __future__ import annotations

import time
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node


def fast_executor(context: Optional[rclpy.Context] = None) -> Executor:
    """``rclpy.experimental.EventsExecutor`` (≈1.5× the round trips/s of the
    SingleThreadedExecutor here), or a SingleThreadedExecutor when unavailable.

    Note: EventsExecutor ``spin_until_future_complete`` without a timeout can hang;
    always pass ``timeout_sec``.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until_shutdown(executor: Executor, context: Optional[rclpy.Context] = None,
                        period_s: float = 0.25, ok_check_s: float = 0.01) -> None:
    """Spin ``executor`` until ``context`` (default: the global one) shuts down.

    Uses ``spin_once(timeout_sec=period_s)`` in a loop, never the executor's own
    ``spin()``: with rclpy 7.1.6 wheels, ``EventsExecutor.spin()`` was *measured*
    to busy-loop at ~90 % CPU without ever running a callback, and to ignore
    SIGINT/SIGTERM; ``spin_once`` with a timeout works. ``spin_once`` runs one
    callback, so the lockstep pair calls it twice a sample: ``context.ok()`` (a lock
    and a call into rcl, 8 % of the composed host's time when asked every time) is
    asked at most every ``ok_check_s`` [s] while callbacks come, and after every idle
    ``spin_once``; a shutdown is seen within ``period_s + ok_check_s``.
    """
    context = context if context is not None else rclpy.get_default_context()
    clock = time.monotonic
    next_check = 0.0
    while True:
        now = clock()
        if now >= next_check:
            if not context.ok():
                return
            next_check = now + ok_check_s
        executor.spin_once(timeout_sec=period_s)


def run_node(node_factory: Callable[[], Node], name: str,
             args: Optional[Sequence[str]] = None, lockstep: bool = False) -> int:
    """The ``main()`` of every ilc-motion node (ros2/demos style): init rclpy (a
    command line rcl refuses, e.g. a malformed ``--params-file``, exits 1 with a
    clear message), build the node (a bad parameter exits 1, no traceback), spin
    until Ctrl-C / SIGTERM / shutdown, then destroy the node and shut down.

    Args:
        node_factory: builds the node (may raise ParameterError).
        name: the node's name for messages before the node exists.
        args: command line (None: sys.argv).
        lockstep: spin the lockstep hot path with :func:`fast_executor` and
            :func:`spin_until_shutdown`; otherwise a SingleThreadedExecutor.
    Returns:
        The process exit code: 0, or 1 for a bad configuration.
    """
    return run_nodes((node_factory,), name, args, lockstep)


def run_nodes(node_factories: Sequence[Callable[[], Node]], name: str,
              args: Optional[Sequence[str]] = None, lockstep: bool = False,
              connect: Optional[Callable[[Executor, list[Node]], None]] = None) -> int:
    """:func:`run_node` for several nodes in one process, on one executor (manual
    composition): each node keeps its own name and its node-name-scoped parameters
    (``<node>: {ros__parameters: ...}`` sections of the ``--params-file`` files;
    ``/**`` sections apply to every node). A node that cannot be built exits 1
    after the nodes built before it are destroyed.

    Args:
        node_factories: build the nodes, in this order (each may raise ParameterError).
        name: the process's name for messages before the nodes exist.
        connect: called with the executor and the nodes once all are built, before
            the first spin (the composed host wires its nodes together there).
    """
    from rclpy.executors import ExternalShutdownException

    from .params import ParameterError, exit_on_parameter_error, init_or_exit
    if init_or_exit(args, name):
        return 1
    nodes: list[Node] = []
    try:
        # The executor first: a node logs "ready" from its constructor, and a SIGINT
        # that follows at once (a test stopping it) must not land inside the executor's
        # construction (rclpy then prints a traceback from Executor.__del__).
        executor = fast_executor() if lockstep else SingleThreadedExecutor()
        for factory in node_factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        if connect is not None:
            connect(executor, nodes)
        if lockstep:
            spin_until_shutdown(executor)
        else:
            executor.spin()
    except ParameterError as exc:
        return exit_on_parameter_error(exc, name)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
