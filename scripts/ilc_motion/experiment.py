"""An experiment as data: its settings (:class:`ExperimentConfig`, the experiment YAML
overridden by the CLI), the graph table (which nodes, which packages, which endpoints
make a node "up") and the quantities several nodes share.

Nothing here starts a process or touches ROS; :mod:`ilc_motion.orchestrator` runs it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import ExperimentError
from .launcher import NodeSpec, package_prefix

#: (node name, package, executable) of the graph, in start order.
GRAPH: tuple[tuple[str, str, str], ...] = (
    ('trajectory_server', 'trajectory_server', 'trajectory_server'),
    ('slider_sim', 'slider_sim', 'slider_sim'),
    ('pd_controller', 'ilc_controller', 'pd_controller'),
    ('ilc_learner', 'ilc_controller', 'ilc_learner'),
)
NODE_NAMES = tuple(name for name, _, _ in GRAPH)

DESIGN_CHECKS = ('refuse', 'warn', 'off')

#: Endpoints each node must have (again) before it counts as up: (topic, 'pub'|'sub').
NODE_ENDPOINTS: dict[str, tuple[tuple[str, str], ...]] = {
    'trajectory_server': (('reference', 'pub'),),
    'slider_sim': (('trial/start', 'sub'), ('slider/state', 'pub'),
                   ('slider/command', 'sub')),
    'pd_controller': (('trial/start', 'sub'), ('slider/state', 'sub'),
                      ('slider/command', 'pub'), ('ilc/trial_data', 'pub'),
                      ('ilc/feedforward', 'sub'), ('reference', 'sub')),
    'ilc_learner': (('ilc/trial_data', 'sub'), ('ilc/feedforward', 'pub'),
                    ('reference', 'sub')),
}
#: Nodes a running trial does not need (restarted once the trial's data is in).
NOT_IN_LOOP = frozenset({'ilc_learner', 'trajectory_server'})

#: Quantities several nodes declare that must agree: parameter -> nodes. Set one
#: (experiment file or --set) and the orchestrator gives it to all; two different
#: values are refused before anything starts.
SHARED_PARAMETERS: dict[str, tuple[str, ...]] = {
    'dt_s': ('trajectory_server', 'slider_sim'),
    'current_limit_a': ('slider_sim', 'pd_controller', 'ilc_learner'),
}


@dataclass
class ExperimentConfig:
    """Settings of an experiment (the experiment YAML, overridden by the CLI).

    Attributes:
        name: run name (folder suffix).
        iterations: ILC iterations after trial 0 (trials 0 .. iterations).
        tolerance_m: stop when max|e| <= tolerance [m] (0 = run every iteration).
        pd_only: learner disabled (Δu = 0); only trial 0 unless iterations is given.
        record: write one bag per trial.
        ready_timeout_s: deadline for the graph to become ready [s].
        trial_timeout_s: deadline for one trial's data and next feed-forward [s].
        bag_drain_timeout_s: deadline for the recorder to hold the whole trial [s].
        strict_bags: abort on a bag that lacks samples (default: warn, go on; the run
            then ends with :attr:`Orchestrator.incomplete_bags` non-empty).
        max_restarts: restarts allowed per node when its process exits (0 = a node
            that exits fails the experiment, as before).
        restart_timeout_s: deadline for a restarted node to be up again [s].
        learner_resume_grace_s: after a learner restart, how long to wait for it to
            learn the latched trial data of the last trial before that trial is run
            again [s].
        max_trial_reruns: how often one trial may run again after it stalled (no trial
            data within trial_timeout_s while every node was alive).
        start_resend_s: with recording on, ``trial/start`` k is sent again (new seq)
            when the recorder has seen no state of trial k this long after the start
            [s] (a start lost while DDS re-matched a paused plant).
        design_check: convergence analysis of the ILC design before any trial
            (scripts/analyze_convergence.py): 'refuse' a design it flags (not
            monotonically convergent, or a sampled learning circle above 1),
            'warn' and run it anyway, or 'off'.
        nodes: per-node parameter overrides, ``{node name: {param: value}}``.
        composed: run slider_sim and pd_controller as two nodes in one process
            (``ilc_composition lockstep_host``, :mod:`ilc_motion.composed`) instead
            of one process each.
    """

    name: str = 'experiment'
    iterations: int = 30
    tolerance_m: float = 0.0
    pd_only: bool = False
    record: bool = True
    ready_timeout_s: float = 60.0
    trial_timeout_s: float = 60.0
    bag_drain_timeout_s: float = 10.0
    strict_bags: bool = False
    max_restarts: int = 3
    restart_timeout_s: float = 30.0
    learner_resume_grace_s: float = 3.0
    max_trial_reruns: int = 2
    start_resend_s: float = 2.0
    design_check: str = 'refuse'
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    composed: bool = False

    @classmethod
    def from_yaml(cls, path: Path | str) -> 'ExperimentConfig':
        """Read an experiment file; unknown keys or nodes raise ExperimentError."""
        with open(path) as handle:
            raw = yaml.safe_load(handle) or {}
        if not isinstance(raw, dict):
            raise ExperimentError(f'{path}: an experiment file is a mapping')
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ExperimentError(f'{path}: unknown keys {unknown} (known: {sorted(known)})')
        config = cls(**raw)
        config.nodes = {k: dict(v or {}) for k, v in (config.nodes or {}).items()}
        bad = sorted(set(config.nodes) - set(NODE_NAMES))
        if bad:
            raise ExperimentError(f'{path}: unknown nodes {bad} (nodes: {list(NODE_NAMES)})')
        config.validate()
        return config

    def validate(self) -> None:
        if self.iterations < 0:
            raise ExperimentError(f'iterations must be >= 0, got {self.iterations}')
        if not (self.tolerance_m >= 0.0 and math.isfinite(self.tolerance_m)):
            raise ExperimentError(f'tolerance_m must be finite and >= 0, got {self.tolerance_m}')
        if self.design_check not in DESIGN_CHECKS:
            raise ExperimentError(f'design_check must be one of {list(DESIGN_CHECKS)}, '
                                  f'got {self.design_check!r}')
        for name in ('ready_timeout_s', 'trial_timeout_s', 'bag_drain_timeout_s',
                     'restart_timeout_s', 'learner_resume_grace_s', 'start_resend_s'):
            if not getattr(self, name) > 0:
                raise ExperimentError(f'{name} must be > 0')
        if self.max_restarts < 0:
            raise ExperimentError(f'max_restarts must be >= 0, got {self.max_restarts}')
        if self.max_trial_reruns < 0:
            raise ExperimentError(f'max_trial_reruns must be >= 0, got {self.max_trial_reruns}')


def load_node_defaults(node: str, package: str) -> dict[str, Any]:
    """``ros__parameters`` of ``<prefix>/share/<package>/config/<node>.yaml``
    (``/**`` and ``<node>`` sections merged), {} when the file does not exist."""
    path = package_defaults_path(node, package)
    if not path.is_file():
        return {}
    with open(path) as handle:
        raw = yaml.safe_load(handle) or {}
    params: dict[str, Any] = {}
    for key in ('/**', node, f'/{node}'):
        params.update((raw.get(key) or {}).get('ros__parameters') or {})
    return params


def package_defaults_path(node: str, package: str) -> Path:
    return package_prefix(package) / 'share' / package / 'config' / f'{node}.yaml'


def resolve_shared(overrides: Mapping[str, Mapping[str, Any]],
                   defaults: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The one value of each :data:`SHARED_PARAMETERS` quantity: the value the
    experiment sets (for any of its nodes), else the common package default.

    Raises:
        ExperimentError: two nodes are given (or default to) different values.
    """
    out: dict[str, Any] = {}
    for param, nodes in SHARED_PARAMETERS.items():
        given = {node: overrides[node][param] for node in nodes
                 if param in overrides.get(node, {})}
        source = given or {node: defaults[node][param] for node in nodes
                           if param in defaults.get(node, {})}
        values = set(source.values())
        if len(values) > 1:
            what = ', '.join(f'{node}.{param}={value!r}' for node, value in source.items())
            raise ExperimentError(f'{param} must be the same for {", ".join(nodes)} '
                                  f'(set it once, for any of them): {what}')
        if values:
            out[param] = values.pop()
    return out


def check_shared_parameters(config: ExperimentConfig) -> dict[str, Any]:
    """:func:`resolve_shared` for an experiment (package defaults from the ament
    index): the value of each shared quantity, or ExperimentError before any node starts."""
    overrides = {name: dict(config.nodes.get(name, {})) for name in NODE_NAMES}
    defaults = {name: load_node_defaults(name, package) for name, package, _ in GRAPH}
    return resolve_shared(overrides, defaults)


def config_with_overrides(base: ExperimentConfig, **changes: Any) -> ExperimentConfig:
    """A copy of ``base`` with the non-None ``changes`` applied."""
    values = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(base, **values)


def merge_node_overrides(config: ExperimentConfig,
                         extra: Mapping[str, Mapping[str, Any]]) -> ExperimentConfig:
    """``config`` with ``extra`` node overrides merged in (extra wins)."""
    nodes = {k: dict(v) for k, v in config.nodes.items()}
    for node, params in extra.items():
        if node not in NODE_NAMES:
            raise ExperimentError(f'unknown node {node!r} (nodes: {list(NODE_NAMES)})')
        nodes.setdefault(node, {}).update(params)
    return dataclasses.replace(config, nodes=nodes)


def node_specs(config: ExperimentConfig, run_dir: Path, key_file: Path | None = None
               ) -> tuple[list[NodeSpec], dict[str, dict[str, Any]]]:
    """Every node's launch spec (package defaults + the experiment's overrides, the
    shared quantities (:data:`SHARED_PARAMETERS`) resolved, the learner's trial store in
    ``run_dir/learner``, the graph key's path) and every node's effective parameters."""
    from ilc_motion_common.graph_auth import KEY_PARAMETER
    overrides = {name: dict(config.nodes.get(name, {})) for name in NODE_NAMES}
    defaults = {name: load_node_defaults(name, package) for name, package, _ in GRAPH}
    for param, value in check_shared_parameters(config).items():
        for node in SHARED_PARAMETERS[param]:
            overrides[node][param] = value
    specs = []
    effective: dict[str, dict[str, Any]] = {}
    for name, package, executable in GRAPH:
        own = overrides[name]
        if name == 'ilc_learner':
            own.setdefault('storage_dir', str((run_dir / 'learner').resolve()))
            if config.pd_only:
                own['enabled'] = False
        if key_file is not None:
            own[KEY_PARAMETER] = str(key_file.resolve())
        defaults_file = package_defaults_path(name, package)
        params_files = [defaults_file] if defaults_file.is_file() else []
        effective[name] = {**defaults[name], **own}
        specs.append(NodeSpec(package, executable, name, params_files=params_files,
                              parameters=own))
    if config.composed:  # slider_sim + pd_controller in one process
        from .composed import compose_specs
        specs = compose_specs(specs, effective)
    return specs, effective
