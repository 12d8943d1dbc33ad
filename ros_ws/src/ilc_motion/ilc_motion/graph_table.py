"""The graph as a table: which nodes, which packages and executables, the module that
declares each node's parameters, the endpoints that make a node "up", who publishes
each topic, and the quantities several nodes share. Data only (no process, no ROS).
"""
from __future__ import annotations

from ilc_composition import RECORD_TAP
from ilc_motion_common import topics

#: (node name, package, executable) of the graph, in start order.
GRAPH: tuple[tuple[str, str, str], ...] = (
    ('trajectory_server', 'trajectory_server', 'trajectory_server'),
    ('slider_sim', 'slider_sim', 'slider_sim'),
    ('pd_controller', 'ilc_controller', 'pd_controller'),
    ('ilc_learner', 'ilc_controller', 'ilc_learner'),
)
NODE_NAMES = tuple(name for name, _, _ in GRAPH)
#: The module of each node whose ``PARAMETERS`` (ParamSpecs) declare its parameters:
#: the one home of every default, range and description.
NODE_MODULES: dict[str, str] = {
    'trajectory_server': 'trajectory_server.trajectory_server_node',
    'slider_sim': 'slider_sim.sim_params',
    'pd_controller': 'ilc_controller.pd_controller_params',   # no rclpy
    'ilc_learner': 'ilc_controller.learner_params',   # no rclpy: the CLI reads it
}

#: Endpoints each node must have (again) before it counts as up: (topic, 'pub'|'sub').
NODE_ENDPOINTS: dict[str, tuple[tuple[str, str], ...]] = {
    'trajectory_server': ((topics.REFERENCE, 'pub'),),
    'slider_sim': ((topics.TRIAL_START, 'sub'), (topics.SLIDER_STATE, 'pub'),
                   (topics.SLIDER_COMMAND, 'sub')),
    'pd_controller': ((topics.TRIAL_START, 'sub'), (topics.SLIDER_STATE, 'sub'),
                      (topics.SLIDER_COMMAND, 'pub'), (topics.TRIAL_DATA, 'pub'),
                      (topics.FEEDFORWARD, 'sub'), (topics.REFERENCE, 'sub')),
    'ilc_learner': ((topics.TRIAL_DATA, 'sub'), (topics.FEEDFORWARD, 'pub'),
                    (topics.REFERENCE, 'sub')),
    RECORD_TAP: ((topics.RECORDED_SAMPLES, 'pub'),),   # lockstep_host's third node
}
#: The orchestrator's own node (it publishes trial/start).
ORCHESTRATOR_NODE = 'ilc_orchestrator'
#: Topic -> the node that publishes it: what a refusal of a message on it names the
#: other publishers against (the recorder's, see ilc_motion.recorder).
TOPIC_PRODUCERS: dict[str, str] = {
    **{topic: node for node, endpoints in NODE_ENDPOINTS.items()
       for topic, kind in endpoints if kind == 'pub'},
    topics.TRIAL_START: ORCHESTRATOR_NODE,
    topics.COMMAND_TIMING: 'slider_sim',   # wall-clock trials only
}
#: Nodes a running trial does not need (restarted once the trial's data is in).
NOT_IN_LOOP = frozenset({'ilc_learner', 'trajectory_server'})

#: Quantities several nodes declare that must agree: parameter -> nodes. An experiment
#: sets one once, under ``shared:`` (or ``--set shared.<param>=<value>``), and the
#: orchestrator gives it to every node listed; a node section setting it is refused.
SHARED_PARAMETERS: dict[str, tuple[str, ...]] = {
    'dt_s': ('trajectory_server', 'slider_sim'),
    'current_limit_a': ('slider_sim', 'pd_controller', 'ilc_learner'),
    'joint_names': ('trajectory_server', 'slider_sim', 'pd_controller', 'ilc_learner'),
}
