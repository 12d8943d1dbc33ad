"""An experiment as data: its settings (:class:`ExperimentConfig`, the experiment YAML
overridden by the CLI), the trial plan (phases), the nodes' parameters checked against
their specs and the launch specs. The graph table (which nodes, which packages, which
endpoints make a node "up", the quantities several nodes share) is
:mod:`.graph_table`'s, re-exported here; whether a run is the paper's, :mod:`.paper_setup`.

Nothing here starts a process or touches ROS; :mod:`ilc_motion.orchestrator` runs it.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ExperimentError
from .graph_table import GRAPH as GRAPH
from .graph_table import NODE_ENDPOINTS as NODE_ENDPOINTS
from .graph_table import NODE_MODULES as NODE_MODULES
from .graph_table import NODE_NAMES as NODE_NAMES
from .graph_table import NOT_IN_LOOP as NOT_IN_LOOP
from .graph_table import ORCHESTRATOR_NODE as ORCHESTRATOR_NODE
from .graph_table import SHARED_PARAMETERS as SHARED_PARAMETERS
from .graph_table import TOPIC_PRODUCERS as TOPIC_PRODUCERS
from .launcher import NodeSpec
from .repo import CONFIG_DIR

DESIGN_CHECKS = ('refuse', 'warn', 'off')


#: The run's settings in its folder (``run_folder.RunFolder.write_params``; read by
#: :meth:`ExperimentConfig.from_run`).
PARAMS_FILE = 'params.yaml'


@dataclass
class ExperimentConfig:
    """Settings of an experiment (the experiment YAML, overridden by the CLI).

    Attributes:
        name: run name (folder suffix).
        iterations: ILC iterations after trial 0 (trials 0 .. iterations).
        tolerance_m: stop when max|e| <= tolerance [m] (0 = run every iteration).
        pd_only: learner disabled (Δu = 0); only trial 0 unless iterations is given.
            Every trial runs PD (no LFFC either).
        lffc_trials: trials 1 .. lffc_trials run LFFC + PD (the plan's phase in
            ``trial/start``, :func:`trial_phase`); trial 0 is PD, later trials ILC
            (alternating with EXCITATION trials for the model-free law).
        record: write one bag per trial.
        ready_timeout_s: deadline for the graph to become ready [s].
        trial_timeout_s: deadline for one trial's data (counted from its last new
            state: a trial stalls when no state comes for this long) and for the next
            feed-forward [s].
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
            state for trial_timeout_s while every node was alive).
        start_resend_s: with recording on, ``trial/start`` k is sent again (new seq)
            when the recorder has seen no state of trial k this long after the start
            [s] (a start lost while DDS re-matched a paused plant).
        design_check: convergence analysis of the ILC design before any trial
            (scripts/analyze_convergence.py): 'refuse' a design it flags (not
            monotonically convergent, or a sampled learning circle above 1),
            'warn' and run it anyway, or 'off'.
        nodes: per-node parameter overrides, ``{node name: {param: value}}``, checked
            against the nodes' ParamSpecs before anything starts.
        shared: the quantities of :data:`SHARED_PARAMETERS` (e.g. ``dt_s``), set once
            for every node that declares them.
        composed: run slider_sim and pd_controller as two nodes in one process
            (``ilc_composition lockstep_host``, :mod:`ilc_motion.composed`) instead
            of one process each.
        dds_partition: '' (default): the graph's data is in the domain's default DDS
            partition, seen by every node of the domain; a name: only in that partition
            (:mod:`ilc_motion.dds_partition`, Fast DDS), so a node outside it costs the
            graph nothing; a tool that should see the data loads the run's
            ``dds_partition.xml``.
    """

    name: str = 'experiment'
    iterations: int = 30
    tolerance_m: float = 0.0
    pd_only: bool = False
    lffc_trials: int = 0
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
    shared: dict[str, Any] = field(default_factory=dict)
    composed: bool = False
    dds_partition: str = ''

    @classmethod
    def from_yaml(cls, path: Path | str) -> 'ExperimentConfig':
        """Read an experiment file (values as :mod:`ilc_motion.yaml_values` reads them:
        1e-6 a number, NaN refused with its line and column); unknown keys or nodes, a
        value of the wrong type raise ExperimentError naming the file and the key.
        """
        from .yaml_values import load_yaml
        try:
            raw = load_yaml(Path(path).read_text(), str(path)) or {}
        except ValueError as exc:
            raise ExperimentError(str(exc)) from None
        return cls.from_mapping(raw, str(path))

    @classmethod
    def from_run(cls, run_dir: Path | str) -> 'ExperimentConfig':
        """The experiment a run folder ran (its ``params.yaml``'s ``experiment``), to
        resume it; ExperimentError naming the file when it is missing or not a run's.
        """
        path = Path(run_dir) / PARAMS_FILE
        from .yaml_values import load_yaml
        try:
            doc = load_yaml(path.read_text(), str(path))
        except (OSError, ValueError) as exc:
            raise ExperimentError(f'{run_dir} is not a run folder to resume: {exc}') from None
        if not isinstance(doc, dict) or not isinstance(doc.get('experiment'), dict):
            raise ExperimentError(f'{path}: no "experiment:" mapping (not a run\'s params.yaml)')
        return cls.from_mapping(doc['experiment'], f'{path} experiment')

    @classmethod
    def from_mapping(cls, raw: Any, path: str) -> 'ExperimentConfig':
        """An experiment from a read experiment file ``raw``; errors name ``path``."""
        if not isinstance(raw, dict):
            raise ExperimentError(f'{path}: an experiment file is a mapping')
        defaults = {f.name: f.default if f.default is not dataclasses.MISSING
                    else f.default_factory() for f in dataclasses.fields(cls)}  # type: ignore[operator]
        problems = [f'{key}: unknown key{_did_you_mean(str(key), defaults)}'
                    for key in raw if key not in defaults]
        problems += [f'{key} = {value!r} has type {type(value).__name__}, expected '
                     f'{type(defaults[key]).__name__}'
                     for key, value in raw.items() if key in defaults
                     and not _same_kind(value, defaults[key])]
        if problems:
            raise ExperimentError(f'{path}: ' + '; '.join(problems))
        config = cls(**raw)
        from ilc_motion_common.params import flat_parameters
        # per-joint values nested as in a params file (gantry_x: {mass_kg: 0.9}) read as
        # '<joint>.<name>', the form --set and the nodes use
        config.nodes = {k: flat_parameters(v or {}) for k, v in (config.nodes or {}).items()}
        config.shared = dict(config.shared or {})
        config.validate()
        check_parameters(config, str(path))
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
        from .dds_partition import check_partition_name
        check_partition_name(self.dds_partition)
        if self.lffc_trials < 0:
            raise ExperimentError(f'lffc_trials must be >= 0, got {self.lffc_trials}')
        if 'lffc_trials' in (self.nodes or {}).get('pd_controller', {}):
            raise ExperimentError('lffc_trials is a setting of the experiment (top level '
                                  '`lffc_trials: N`, --lffc-trials N), not a pd_controller '
                                  "parameter: the plan sends each trial's phase")
        if self.max_restarts < 0:
            raise ExperimentError(f'max_restarts must be >= 0, got {self.max_restarts}')
        if self.max_trial_reruns < 0:
            raise ExperimentError(f'max_trial_reruns must be >= 0, got {self.max_trial_reruns}')
        if 'storage_dir' in (self.nodes or {}).get('ilc_learner', {}):
            raise ExperimentError('ilc_learner.storage_dir belongs to the run folder '
                                  '(<run folder>/learner): to continue a run, give '
                                  '--resume RUN_DIR (or its --run-dir)')


def _did_you_mean(name: str, known: Any) -> str:
    """`` (did you mean X?)`` for the closest of ``known`` (names), else the list."""
    import difflib
    close = difflib.get_close_matches(name, sorted(known), n=1)
    return f' (did you mean {close[0]}?)' if close else f' (known: {", ".join(sorted(known))})'


def _same_kind(value: Any, default: Any) -> bool:
    """True when ``value`` fits a field whose default is ``default`` (an int a float's)."""
    if isinstance(default, bool) or isinstance(value, bool):
        return type(value) is type(default)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    if isinstance(default, dict):
        return value is None or isinstance(value, dict)
    return isinstance(value, type(default))


def trial_phase(k: int, lffc_trials: int, pd_only: bool = False,
                excitation: bool = False) -> int:
    """The plan's phase of trial k (``ilc_motion_common.array_codec.PHASE_*``): PD for
    trial 0 (and every trial of a PD-only run), LFFC for 1 .. lffc_trials, ILC after.
    With ``excitation`` (a law that needs an extra trial per update, :func:`plan_excitation`)
    the trials after the LFFC ones alternate EXCITATION, ILC, EXCITATION, ...: the
    last PD / LFFC trial is the first trial k the model-free law learns from (its
    error is the error at the feed-forward it applied), so trial lffc_trials + 1 is its
    EXCITATION trial, lffc_trials + 2 the first ILC trial with an updated Δu.
    """
    from ilc_motion_common.array_codec import PHASE_EXCITATION, PHASE_ILC, PHASE_LFFC, PHASE_PD
    if k == 0 or pd_only:
        return PHASE_PD
    if k <= lffc_trials:
        return PHASE_LFFC
    return PHASE_EXCITATION if excitation and (k - lffc_trials) % 2 == 1 else PHASE_ILC


def plan_excitation(effective: Mapping[str, Mapping[str, Any]]) -> bool:
    """Does the plan run EXCITATION trials? Yes when the learner's effective ``law``
    needs one before each update (``ilc_controller.laws.needs_excitation``: model_free)
    and learning is enabled.
    """
    from ilc_controller.laws import needs_excitation
    learner = effective.get('ilc_learner', {})
    return bool(learner.get('enabled', True)) and needs_excitation(
        str(learner.get('law', 'pd_type')))


def node_parameter_specs(node: str) -> tuple[Any, ...]:
    """The ParamSpecs ``node`` declares (its module's ``PARAMETERS``)."""
    return tuple(importlib.import_module(NODE_MODULES[node]).PARAMETERS)


def node_defaults(node: str) -> dict[str, Any]:
    """``{parameter: default}`` of ``node``, from its ParamSpecs."""
    from ilc_motion_common.params import spec_defaults
    return spec_defaults(node_parameter_specs(node))


def load_node_defaults(node: str, package: str | None = None) -> dict[str, Any]:
    """:func:`node_defaults` (``package`` is not needed: kept for callers that give it)."""
    return node_defaults(node)


def parameter_problems(nodes: Mapping[str, Mapping[str, Any]],
                       shared: Mapping[str, Any]) -> list[str]:
    """Every problem of per-node overrides and shared quantities against the nodes'
    ParamSpecs, one line each naming node and key: unknown nodes or parameters, wrong
    types, out of range, a shared quantity set for one node.
    """
    from ilc_motion_common.params import value_problems
    problems: list[str] = []
    for node, params in nodes.items():
        if node not in NODE_MODULES:
            problems.append(f'nodes.{node}: unknown node{_did_you_mean(str(node), NODE_NAMES)}')
            continue
        for key in params:
            if key in SHARED_PARAMETERS:
                problems.append(f'nodes.{node}.{key}: {key} is shared by '
                                f'{", ".join(SHARED_PARAMETERS[key])}: set it once under '
                                f'shared: (--set shared.{key}=VALUE)')
        own = {k: v for k, v in params.items() if k not in SHARED_PARAMETERS}
        problems += [f'nodes.{node}.{line}'
                     for line in value_problems(node_parameter_specs(node), own,
                                                shared.get('joint_names'))]
    for key, value in shared.items():
        if key not in SHARED_PARAMETERS:
            problems.append(f'shared.{key}: not a shared quantity (shared: '
                            f'{", ".join(SHARED_PARAMETERS)}; node parameters go under '
                            'nodes: <node>:)')
            continue
        node = SHARED_PARAMETERS[key][0]
        problems += [f'shared.{line}'
                     for line in value_problems(node_parameter_specs(node), {key: value})]
    return problems


def check_parameters(config: 'ExperimentConfig', where: str = 'experiment') -> None:
    """Raise ExperimentError naming ``where`` (the file, or --set) and every bad node
    parameter or shared quantity of ``config`` (:func:`parameter_problems`).
    """
    problems = parameter_problems(config.nodes, config.shared)
    if problems:
        raise ExperimentError(f'{where}: invalid parameters:\n  - ' + '\n  - '.join(problems))


def resolve_shared(shared: Mapping[str, Any],
                   defaults: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The one value of each :data:`SHARED_PARAMETERS` quantity: the value the
    experiment sets (``shared:``), else the nodes' common default.

    Raises:
        ExperimentError: the nodes' defaults differ (a drifted ParamSpec).
    """
    out: dict[str, Any] = {}
    for param, nodes in SHARED_PARAMETERS.items():
        if param in shared:
            out[param] = shared[param]
            continue
        source = {node: defaults[node][param] for node in nodes
                  if param in defaults.get(node, {})}
        values = list(source.values())
        if any(value != values[0] for value in values):
            what = ', '.join(f'{node}.{param}={value!r}' for node, value in source.items())
            raise ExperimentError(f'{param} must be the same for {", ".join(nodes)}, but '
                                  f'their defaults differ: {what}')
        if values:
            out[param] = values[0]
    return out


def check_shared_parameters(config: ExperimentConfig) -> dict[str, Any]:
    """Check ``config``'s parameters against the nodes' specs (:func:`check_parameters`)
    and return the value of each shared quantity; ExperimentError before any node
    starts.
    """
    check_parameters(config)
    return resolve_shared(config.shared, {name: node_defaults(name) for name in NODE_NAMES})


def config_with_overrides(base: ExperimentConfig, **changes: Any) -> ExperimentConfig:
    """A copy of ``base`` with the non-None ``changes`` applied."""
    values = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(base, **values)


def merge_node_overrides(config: ExperimentConfig,
                         extra: Mapping[str, Mapping[str, Any]],
                         where: str = '--set') -> ExperimentConfig:
    """``config`` with ``extra`` (``--set node.param=value``; ``shared.param=value``
    for a shared quantity) merged in (extra wins), checked against the specs (an
    ExperimentError names ``where``).
    """
    nodes = {k: dict(v) for k, v in config.nodes.items()}
    shared = dict(config.shared)
    for node, params in extra.items():
        if node == 'shared':
            shared.update(params)
        else:
            nodes.setdefault(node, {}).update(params)
    extra_nodes = {node: params for node, params in extra.items() if node != 'shared'}
    # the merged shared quantities: a per-joint --set is checked against the
    # experiment's joint_names
    problems = parameter_problems(extra_nodes, shared)
    if problems:
        raise ExperimentError(f'{where}: invalid parameters:\n  - ' + '\n  - '.join(problems))
    return dataclasses.replace(config, nodes=nodes, shared=shared)


def node_specs(config: ExperimentConfig, run_dir: Path, key_file: Path | None = None
               ) -> tuple[list[NodeSpec], dict[str, dict[str, Any]]]:
    """Every node's launch spec (the experiment's overrides on the node's own defaults, the
    shared quantities (:data:`SHARED_PARAMETERS`) resolved, the learner's trial store in
    ``run_dir/learner``, the graph key's path) and every node's effective parameters.
    """
    from ilc_motion_common.graph_auth import KEY_PARAMETER
    overrides = {name: dict(config.nodes.get(name, {})) for name in NODE_NAMES}
    defaults = {name: node_defaults(name) for name in NODE_NAMES}
    for param, value in check_shared_parameters(config).items():
        for node in SHARED_PARAMETERS[param]:
            overrides[node][param] = value
    specs = []
    effective: dict[str, dict[str, Any]] = {}
    for name, package, executable in GRAPH:
        own = overrides[name]
        if name == 'ilc_learner':
            own['storage_dir'] = str((run_dir / 'learner').resolve())  # the run's own
            if config.pd_only:
                own['enabled'] = False
        if key_file is not None:
            own[KEY_PARAMETER] = str(key_file.resolve())
        effective[name] = {**defaults[name], **own}
        specs.append(NodeSpec(package, executable, name, parameters=own))
    if config.composed:  # slider_sim + pd_controller in one process
        from .composed import compose_specs
        specs = compose_specs(specs, effective)
    return specs, effective


#: The paper's experiment (``make run``'s default): the report judges a run against the
#: paper's figures only when the run is this experiment.
PAPER_EXPERIMENT = CONFIG_DIR / 'default_experiment.yaml'
