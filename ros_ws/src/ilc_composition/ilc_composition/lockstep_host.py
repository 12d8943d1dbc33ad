r"""lockstep_host: slider_sim and pd_controller in ONE process, on one executor.

The lockstep pair composed the way ROS 2 composes C++ components in a container:
two separate nodes (:class:`slider_sim.slider_sim_node.SliderSimNode` and
:class:`ilc_controller.pd_controller_node.PDControllerNode`, the classes of the two
executables) added to one ``EventsExecutor`` (spun with ``spin_once``, see
:func:`ilc_motion_common.executors.spin_until_shutdown`). They still publish on the
same topics (``slider/state``, ``slider/command``, ...), so the learner and any tool
see the same messages as with one process per node. Each hands its samples to the
other in the process, as rclcpp's intra-process communication does
(:mod:`ilc_composition.intra_process`): the controller takes its states, and the plant
its commands, from the other hosted node only, never over DDS.

A third node, ``record_tap`` (:mod:`ilc_composition.record_tap`), sends every state
and command the two publish to the bag recorder in batches on ``recorder/samples``
(the orchestrator's recorder records them from there in composed mode): one
inter-process message per ~100 samples instead of one per sample.

Each node keeps its name and its own parameters: give them as node-name-scoped
sections of ``--params-file`` files (``slider_sim: {ros__parameters: {...}}``,
``pd_controller: {ros__parameters: {...}}``); a ``/**`` section applies to every
node, so a parameter only one node knows is refused by the other. Remap one node
with a node-scoped rule, e.g. ``-r slider_sim:__node:=plant``.

    ros2 run ilc_composition lockstep_host --ros-args \
        --params-file slider_sim_scoped.yaml --params-file pd_controller_scoped.yaml

``slider_sim`` and ``pd_controller`` remain their own executables; this is one more.
Exit code 1 on a bad configuration of either node.
"""
from __future__ import annotations

import sys
from functools import partial

from rclpy.executors import Executor
from rclpy.node import Node

from ilc_controller.pd_controller_node import PDControllerNode
from ilc_motion_common.executors import run_nodes
from slider_sim.slider_sim_node import SliderSimNode

from .intra_process import IntraProcessQueue
from .record_tap import RecordTap

#: The node classes, in the order and with the names of :data:`LOCKSTEP_HOST`.
NODE_CLASSES = (SliderSimNode, PDControllerNode)


def connect(executor: Executor, nodes: list[Node]) -> None:
    """Wire the built nodes (record tap, plant, controller; both built with
    ``stream_in_process``): each stream publisher is tapped for the recorder and hands
    its samples to the other hosted node in the process.
    """
    tap, plant, controller = nodes
    queue = IntraProcessQueue(executor)
    to_controller = controller.in_process_stream_handler()
    to_plant = plant.in_process_stream_handler()
    plant.wrap_stream_publisher(lambda pub: queue.publisher(tap.tap(pub), to_controller))
    controller.wrap_stream_publisher(lambda pub: queue.publisher(tap.tap(pub), to_plant))


def main(args: list[str] | None = None) -> int:
    """Run slider_sim, pd_controller and their record_tap in this process; exit code 1
    on a bad configuration of either.
    """
    factories = [partial(node_class, stream_in_process=True) for node_class in NODE_CLASSES]
    return run_nodes((RecordTap, *factories), 'lockstep_host', args, lockstep=True,
                     connect=connect)


if __name__ == '__main__':
    sys.exit(main())
