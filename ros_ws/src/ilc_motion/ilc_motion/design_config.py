"""The design the analysis studies: the nodes' declared defaults (their ParamSpecs),
the overrides of an experiment file, a run's params.yaml or per-node sections
(:func:`load_config`), then the command-line flags, resolved joint by joint into the
plant, dt [s], PD gains, ILC settings, reference and disturbance (:func:`resolve_joints`).
"""
from __future__ import annotations

import argparse
import difflib
import math
from dataclasses import fields
from pathlib import Path
from typing import Any

from ilc_controller.laws import settings_from_params
from ilc_model.disturbance import Disturbance
from ilc_model.model_file import rigid_slider_document
from ilc_model.slider import FlexibleParams, LinearFrictionPlant, RigidParams
from ilc_motion_common import topics
from ilc_motion_common.params import BUILTIN_PARAMETERS, flat_parameters, joint_values
from trajectory_server.trajectory_server_node import build_reference

from .experiment import PAPER_EXPERIMENT as DEFAULT_CONFIG
from .experiment import node_defaults
from .graph_table import SHARED_PARAMETERS
from .law_flags import law_overrides
from .study_view import ALL_LAWS

__all__ = ['ConfigError', 'DESIGN_NODES', 'load_config', 'design_joints', 'resolve',
           'resolve_joints']

#: The nodes whose parameters describe the design (their defaults: the nodes' ParamSpecs).
DESIGN_NODES = ('slider_sim', 'pd_controller', 'ilc_learner', 'trajectory_server')


class ConfigError(Exception):
    """Bad configuration or argument (exit code 1)."""


def load_config(path: Path | None) -> dict[str, dict[str, Any]]:
    """Defaults merged with the per-node overrides of ``path`` (None: the default
    experiment file if it exists).
    """
    merged = {node: node_defaults(node) for node in DESIGN_NODES}
    explicit = path is not None
    path = path if path is not None else DEFAULT_CONFIG
    if not path.is_file():
        if explicit:
            raise ConfigError(f'config file {path} not found')
        return merged
    from .yaml_values import load_yaml   # numbers as run_experiment reads them
    try:
        data = load_yaml(path.read_text(), str(path)) or {}
    except OSError as exc:
        raise ConfigError(f'cannot read {path}: {exc}') from None
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: top level must be a mapping of node names')
    shared: dict[str, Any] = data['shared'] if isinstance(data.get('shared'), dict) else {}
    if isinstance(data.get('nodes'), dict):  # an experiment file or a run's params.yaml
        data = data['nodes']
    for key, value in shared.items():  # an experiment's shared quantities: every node's
        for node in SHARED_PARAMETERS.get(key, ()):
            if node in merged:
                merged[node][key] = value
    for node in DESIGN_NODES:
        section = data.get(node)
        if section is not None:
            merged[node].update(_node_section(path, node, section, set(merged[node])))
    return merged


def _node_section(path: Path, node: str, section: Any, declared: set[str]) -> dict[str, Any]:
    """The parameters of ``node``'s section of the file at ``path`` (flat
    ``<joint>.<name>`` keys), each one the node declares (ConfigError otherwise).
    """
    if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
        section = section['ros__parameters']
    if not isinstance(section, dict):
        raise ConfigError(f'{path}: {node}: must be a mapping of parameters')
    section = flat_parameters(section)  # gantry_x: {mass_kg: ..} -> gantry_x.mass_kg
    known = declared | BUILTIN_PARAMETERS
    unknown = sorted(key for key in set(section) - known
                     if key.rpartition('.')[2] not in known)  # '<joint>.<name>'
    if unknown:
        raise ConfigError(
            f'{path}: unknown parameter(s) {", ".join(_hint(node, k, known) for k in unknown)}: '
            'the node does not declare them, so they would be analysed as the default'
        )
    return section


def _hint(node: str, key: str, known: set[str]) -> str:
    """``node.key`` with the closest declared name, if any."""
    close = difflib.get_close_matches(key, sorted(known), n=1)
    return f'{node}.{key}' + (f' (did you mean {close[0]}?)' if close else '')


def design_joints(cfg: dict[str, dict[str, Any]]) -> list[tuple[str, dict[str, dict[str, Any]]]]:
    """(joint, that joint's configuration) for each joint of ``cfg`` (slider_sim's
    ``joint_names``): every node's values with the joint's ``<joint>.<name>`` applied
    (:func:`ilc_motion_common.params.joint_values`).
    """
    names = cfg['slider_sim'].get('joint_names') or [topics.SLIDER_JOINT]
    return [(str(joint), {node: joint_values(values, str(joint))
                          for node, values in cfg.items()}) for joint in names]


def _num(cfg: dict[str, Any], key: str, node: str) -> float:
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{node}.{key} must be a finite number, got {value!r}')
    return float(value)


def _plant_fields(params: type, sim: dict[str, Any]) -> dict[str, float]:
    """The slider_sim parameters named as the fields of ``params`` (RigidParams,
    FlexibleParams), each checked as a finite number.
    """
    return {f.name: _num(sim, f.name, 'slider_sim') for f in fields(params)}


def resolve(args: argparse.Namespace) -> dict[str, Any]:
    """The design to analyse (the first joint's; :func:`resolve_joints` for every
    joint): plant, dt, PD gains, ILC settings, reference, disturbance.
    """
    return resolve_joints(args)[0][1]


def _coupled_joint(model_file: Path, joint: str,
                   document: dict[str, Any]) -> tuple[dict[str, Any], Path | None]:
    """(design document, model file) of joint ``joint``: a coupled model file's own
    document of the joint (the coupling is not in the per-joint analysis) and no file;
    another file as it is.
    """
    from ilc_model.coupled_file import coupled_joint_names, joint_documents, read_coupled
    from ilc_model.errors import ModelFileError
    try:
        coupled = read_coupled(model_file)
        if coupled is None:
            return document, model_file
        names = coupled_joint_names(coupled, f'model file {model_file}')
        if joint not in names:
            raise ConfigError(f'model file {model_file} has joints {list(names)}, not {joint}')
        return joint_documents(coupled)[names.index(joint)], None
    except ModelFileError as exc:
        raise ConfigError(str(exc)) from None


def resolve_joints(args: argparse.Namespace) -> list[tuple[str, dict[str, Any]]]:
    """(joint, :func:`resolve`'s design of that joint) for each joint, in order."""
    return [(joint, _resolve_one(cfg, args, joint))
            for joint, cfg in design_joints(load_config(args.config))]


def _resolve_one(cfg: dict[str, dict[str, Any]], args: argparse.Namespace,
                 joint: str = '') -> dict[str, Any]:
    """One joint's design from its configuration (``cfg``: node -> values); a coupled
    model file (``ilc_model.coupled_file``) gives joint ``joint``'s own document.
    """
    sim, pd, il, tr = (cfg['slider_sim'], cfg['pd_controller'], cfg['ilc_learner'],
                       cfg['trajectory_server'])
    _apply_flags(sim, pd, il, args)
    try:
        dt = _num(sim, 'dt_s', 'slider_sim')
        plant = _plant(sim)
        settings = settings_from_params('pd_type', il).validate(dt)
        force = _num(sim, 'disturbance_force_n', 'slider_sim')
        disturbance = (
            Disturbance(force, _num(sim, 'disturbance_start_s', 'slider_sim')) if force else None
        )
        # the reference as trajectory_server builds it, on the plant's dt
        reference = build_reference({**tr, 'dt_s': dt})
        pd_kp, pd_kd = (
            _num(pd, 'kp_a_per_m', 'pd_controller'),
            _num(pd, 'kd_as_per_m', 'pd_controller'),
        )
        # the design model a run of this configuration gives the learner without a
        # model_file (ilc_motion.design_model): the rigid slider with these parameters
        design_document = rigid_slider_document(sim, pd)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if args.n_lift < 4:
        raise ConfigError(f'--n-lift must be >= 4, got {args.n_lift}')
    law = args.law or il.get('law', 'pd_type')
    model_file = args.model_file or (Path(il['model_file']) if il.get('model_file') else None)
    given_model_file = model_file          # (a coupled file: the coupled analysis's)
    if model_file is not None and joint:
        design_document, model_file = _coupled_joint(model_file, joint, design_document)
    law_settings = _law_settings(law, il, settings)
    return {
        'plant': plant,
        'model': sim['model'],
        'dt': dt,
        'pd_kp': pd_kp,
        'pd_kd': pd_kd,
        'settings': settings,
        'reference': reference,
        'disturbance': disturbance,
        'initial_position_m': _num(sim, 'initial_position_m', 'slider_sim'),
        'law': law,
        'law_settings': law_settings,
        'model_file': model_file,
        'design_document': design_document,
        'given_model_file': given_model_file,
        'force_coupling': sim.get('force_coupling') or None,
        'true_model_file': args.true_model_file,
        'current_limit_a': float(il.get('current_limit_a', 0.0) or 0.0),
        'sim_current_limit_a': float(sim.get('current_limit_a', 0.0) or 0.0) or math.inf,
        'learner': il,
        'noise_std_m': float(args.noise_std_m if args.noise_std_m is not None
                             else sim.get('noise_std_m', 0.0) or 0.0),
    }


def _law_settings(law: str, il: dict[str, Any], pd_type_settings: Any) -> Any:
    """The settings of ``law`` from the learner's values ``il`` (pd_type and 'all':
    ``pd_type_settings``); ConfigError for a bad value.
    """
    if law in ('pd_type', ALL_LAWS):
        return pd_type_settings
    try:
        return settings_from_params(law, il)
    except (ValueError, KeyError) as exc:
        raise ConfigError(f'ilc_learner: {exc}') from None


def _apply_flags(sim: dict[str, Any], pd: dict[str, Any], il: dict[str, Any],
                 args: argparse.Namespace) -> None:
    """The command-line flags over the configuration (a flag not given keeps its value)."""
    il.update(law_overrides(args))
    overrides = [
        (sim, 'model', args.model),
        (sim, 'dt_s', args.dt),
        (pd, 'kp_a_per_m', args.pd_kp),
        (pd, 'kd_as_per_m', args.pd_kd),
        (il, 'learning_signal', args.signal),
        (il, 'kp', args.kp),
        (il, 'kd_s', args.kd),
        (il, 'lead_samples', args.lead),
        (il, 'q_cutoff_hz', args.q_cutoff),
        (il, 'q_order', args.q_order),
        (sim, 'disturbance_force_n', args.disturbance_force),
        (sim, 'disturbance_start_s', args.disturbance_start),
    ]
    for section, key, value in overrides:
        if value is not None:
            section[key] = value


def _plant(sim: dict[str, Any]) -> LinearFrictionPlant:
    """The linear part of slider_sim's plant (``model``: rigid or flexible)."""
    rigid = RigidParams(**_plant_fields(RigidParams, sim))
    model = sim['model']
    if model == 'rigid':
        return LinearFrictionPlant.rigid(rigid)
    if model == 'flexible':
        flex = FlexibleParams(**_plant_fields(FlexibleParams, sim))
        return LinearFrictionPlant.flexible(rigid, flex)
    raise ConfigError(f"slider_sim.model must be 'rigid' or 'flexible', got {model!r}")
