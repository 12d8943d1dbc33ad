"""Composed mode of an experiment: slider_sim and pd_controller in one process.

With ``composed: true`` in the experiment file (``run_experiment.py --composed``) the
orchestrator starts ``ros2 run ilc_composition lockstep_host`` in place of the two
processes ``slider_sim`` and ``pd_controller``: the same two nodes, with their own
names and parameters, on one executor in one process, publishing on the same topics
(the bags hold the same messages). The two hand each other their states and
commands in the process (:func:`in_process_endpoints`: those two subscriptions
are not in the graph). The default stays one process per node.

:func:`compose_specs` turns the graph's node specs into the process specs;
:func:`process_nodes` tells which nodes a process runs (a restarted host must
bring both nodes' endpoints back).

Parameters: a node process gets its package defaults (``/**`` sections) and the
experiment's overrides as files that apply to that process's one node. In the
composed process a ``/**`` section would reach both nodes, so each hosted node gets
one file with its effective parameters (defaults + overrides, as in params.yaml)
under its own name.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from .launcher import LaunchError, NodeSpec, write_params_file

__all__ = ['HOST_PACKAGE', 'HOST_EXECUTABLE', 'hosted_nodes', 'ComposedSpec',
           'compose_specs', 'process_nodes', 'batched_topics', 'recorder_source',
           'in_process_endpoints']

HOST_PACKAGE = 'ilc_composition'
HOST_EXECUTABLE = 'lockstep_host'


def _host_package() -> Any:
    try:
        import ilc_composition
    except ImportError as exc:
        raise LaunchError(f'composed mode needs the {HOST_PACKAGE} package ({exc}); build '
                          'the workspace (make build)') from None
    return ilc_composition


def hosted_nodes() -> tuple[str, ...]:
    """Names of the graph's nodes ``lockstep_host`` runs (``ilc_composition.LOCKSTEP_HOST``)."""
    return _host_package().LOCKSTEP_HOST


def recorder_source() -> str:
    """The node of ``lockstep_host`` that sends its samples to the recorder in batches."""
    return _host_package().RECORD_TAP


def batched_topics(composed: bool) -> tuple[str, ...]:
    """The topics whose samples the recorder gets in batches from :func:`recorder_source`
    (``BagRecorder(batched=...)``): state and command when ``composed``, else none.
    """
    from ilc_motion_common import topics
    return (topics.SLIDER_STATE, topics.SLIDER_COMMAND) if composed else ()


def in_process_endpoints(composed: bool) -> frozenset[tuple[str, str, str]]:
    """The (node, topic, 'sub') endpoints not in the graph because ``lockstep_host``
    hands those samples from one hosted node to the other in the process (the
    controller's states, the plant's commands) when ``composed``; else none.
    """
    if not composed:
        return frozenset()
    return frozenset((node, topic, 'sub')
                     for node, topic in _host_package().IN_PROCESS_SUBSCRIPTIONS)


@dataclass
class ComposedSpec(NodeSpec):
    """One process running several nodes: ``members`` are their specs (name,
    remappings, namespace), ``parameters_by_node`` their effective parameters. The
    host's own ``params_files`` and ``parameters`` reach every hosted node.
    """

    members: list[NodeSpec] = field(default_factory=list)
    parameters_by_node: dict[str, dict[str, Any]] = field(default_factory=dict)

    def ros_args(self, work_dir: Path) -> list[str]:
        """Node-scoped arguments only: a parameter file per member under its name,
        and its remappings / namespace as ``<node>:from:=to`` rules (a plain
        ``__node:=`` would rename every node of the process).
        """
        args = [a for f in self.params_files for a in ('--params-file', str(f))]
        if self.parameters:
            path = write_params_file(work_dir / f'{self.name}.overrides.yaml', '/**',
                                     self.parameters)
            args += ['--params-file', str(path)]
        for member in self.members:
            for src, dst in member.remappings.items():
                args += ['-r', f'{member.name}:{src}:={dst}']
            if member.namespace:
                args += ['-r', f'{member.name}:__ns:={member.namespace}']
            params = self.parameters_by_node.get(member.name, {})
            if params:
                path = write_params_file(work_dir / f'{member.name}.composed.yaml',
                                         member.name, params)
                args += ['--params-file', str(path)]
        return args + ['--log-level', self.log_level]


def compose_specs(specs: Sequence[NodeSpec],
                  effective: Mapping[str, Mapping[str, Any]]) -> list[NodeSpec]:
    """``specs`` with the hosted nodes' specs replaced by one :class:`ComposedSpec`
    (named ``lockstep_host``, at the place of the first hosted node).

    Args:
        specs: one spec per node, in start order.
        effective: effective parameters per node name (package defaults + overrides).
    Raises:
        LaunchError: a hosted node has no spec.
    """
    hosted = hosted_nodes()
    members = [s for s in specs if s.name in hosted]
    missing = sorted(set(hosted) - {s.name for s in members})
    if missing:
        raise LaunchError(f'composed mode: no spec for {missing}')
    host = ComposedSpec(HOST_PACKAGE, HOST_EXECUTABLE, HOST_EXECUTABLE, members=members,
                        parameters_by_node={m.name: dict(effective.get(m.name, {}))
                                            for m in members},
                        log_level=members[0].log_level)
    out: list[NodeSpec] = []
    for spec in specs:
        if spec.name not in hosted:
            out.append(spec)
        elif spec is members[0]:
            out.append(host)
    return out


def process_nodes(process: str) -> tuple[str, ...]:
    """The node names the process ``process`` runs (itself for a one-node process;
    ``lockstep_host``: the hosted nodes and its record tap).
    """
    return (_host_package().LOCKSTEP_HOST_PROCESS if process == HOST_EXECUTABLE
            else (process,))
