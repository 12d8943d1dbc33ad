"""Composed mode: the process specs, and node-scoped arguments only (no ROS needed)."""
from __future__ import annotations

from pathlib import Path

import yaml

from ilc_motion.composed import ComposedSpec, compose_specs, in_process_endpoints, process_nodes
from ilc_motion.experiment import NODE_ENDPOINTS
from ilc_motion.launcher import NodeSpec
from ilc_motion.orchestrator import GRAPH, ExperimentConfig


def _specs() -> list[NodeSpec]:
    return [NodeSpec(package, executable, name, params_files=[Path(f'/x/{name}.yaml')],
                     parameters={'p': name})
            for name, package, executable in GRAPH]


def test_hosted_nodes_become_one_process_in_their_place(tmp_path: Path) -> None:
    effective = {'slider_sim': {'mass_kg': 0.4, 'dt_s': 0.001},
                 'pd_controller': {'kp_a_per_m': 300.0}}
    out = compose_specs(_specs(), effective)
    assert [s.name for s in out] == ['trajectory_server', 'lockstep_host', 'ilc_learner']
    host = out[1]
    assert isinstance(host, ComposedSpec)
    assert (host.package, host.executable) == ('ilc_composition', 'lockstep_host')
    args = host.ros_args(tmp_path)
    assert not any(a.startswith('__node:=') for a in args)  # would rename both nodes
    files = [Path(args[i + 1]) for i, a in enumerate(args) if a == '--params-file']
    docs = [yaml.safe_load(f.read_text()) for f in files]
    # each node's effective parameters, under its own name only (no /** section)
    assert docs == [{'slider_sim': {'ros__parameters': effective['slider_sim']}},
                    {'pd_controller': {'ros__parameters': effective['pd_controller']}}]
    assert args[-2:] == ['--log-level', 'info']


def test_member_remappings_are_node_scoped(tmp_path: Path) -> None:
    specs = _specs()
    specs[1].remappings = {'slider/state': 'plant/state'}
    specs[1].namespace = '/rig'
    args = compose_specs(specs, {})[1].ros_args(tmp_path)
    assert args[:4] == ['-r', 'slider_sim:slider/state:=plant/state',
                        '-r', 'slider_sim:__ns:=/rig']
    assert '--params-file' not in args  # no parameters, no file


def test_process_nodes() -> None:
    assert process_nodes('lockstep_host') == ('slider_sim', 'pd_controller', 'record_tap')
    assert process_nodes('ilc_learner') == ('ilc_learner',)


def test_in_process_endpoints_are_the_hosted_stream_subscriptions() -> None:
    """Composed, the controller's state and the plant's command subscriptions are not in
    the graph (handed over in the host): the supervision leaves exactly those out.
    """
    assert in_process_endpoints(False) == frozenset()
    absent = in_process_endpoints(True)
    assert absent == {('pd_controller', 'slider/state', 'sub'),
                      ('slider_sim', 'slider/command', 'sub')}
    for node, topic, kind in absent:
        assert (topic, kind) in NODE_ENDPOINTS[node]


def test_experiment_file_key(tmp_path: Path) -> None:
    path = tmp_path / 'e.yaml'
    path.write_text('name: x\ncomposed: true\n')
    assert ExperimentConfig.from_yaml(path).composed is True
    assert ExperimentConfig().composed is False
