"""Start and stop the orchestrator's side of a running graph: its ROS context, the
control node (:class:`.control._Control`), the recorder (:class:`.recorder.BagRecorder`,
when the experiment records) and the executor thread that spins them; and at the end
the node processes (SIGINT first, all at once), the executor, the nodes, the context.
"""
from __future__ import annotations

import os
import threading
from typing import Any, Callable, Sequence

from .control import _Control
from .experiment import ExperimentConfig
from .launcher import NodeProcess


def start_ros(domain_id: int, config: ExperimentConfig, key: Any, executor_kind: str,
              phase_of: Callable[[int], int], joint_names: Sequence[str]
              ) -> tuple[Any, _Control, Any, Any]:
    """A ROS context on ``domain_id`` (localhost discovery), the control node (graph key
    ``key``; ``phase_of(k)``: trial k's phase; the reference's ``joint_names``), the
    recorder (None unless ``config.record``) and the started executor thread
    (``executor_kind``: 'events' or 'single'); returns (context, control, recorder,
    thread).
    """
    from .executor_thread import ExecutorThread, make_executor
    from .recorder import BagRecorder
    from .ros_context import new_context
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    context = new_context(domain_id)
    control = _Control(context, key, phase_of, joint_names)
    executor = make_executor(context, executor_kind)
    executor.add_node(control.node)
    recorder = None
    if config.record:
        from .composed import batched_topics
        from .graph_table import TOPIC_PRODUCERS
        recorder = BagRecorder(context=context, batched=batched_topics(config.composed),
                               graph_key=key, producers=TOPIC_PRODUCERS)
        executor.add_node(recorder)
    return context, control, recorder, ExecutorThread(executor).start()


def stop_graph(processes: dict[str, NodeProcess], spinner: Any, nodes: Sequence[Any],
               context: Any) -> None:
    """Stop every node process (in parallel; SIGINT, SIGTERM, SIGKILL, 5 s each), the executor
    thread ``spinner``, destroy ``nodes`` (None entries skipped; a failure ignored) and
    shut ``context`` down; any of them may be None (never started).
    """
    stoppers = [threading.Thread(target=p.stop, kwargs={'timeout_s': 5.0})
                for p in processes.values()]
    for t in stoppers:
        t.start()
    for t in stoppers:
        t.join()
    if spinner is not None:
        spinner.stop()
    for node in nodes:
        if node is None:
            continue
        try:
            node.destroy_node()
        except Exception:
            pass
    if context is not None:
        import rclpy
        rclpy.try_shutdown(context=context)
