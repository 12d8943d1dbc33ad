"""The law-settings check of an experiment before any node starts
(``ilc_controller.settings_check`` on the run's effective parameters): the sample time
(``shared.dt_s``), the trial length (the reference trajectory_server builds), the loop
(the learner's ``model_file``, else the run's rigid slider and PD, the design model a
run gives the learner: ``ilc_motion.design_model``) and the current limit.

:func:`settings_refusals` lists the refusals (one line each); :func:`check_settings_first`
raises :class:`~ilc_motion.errors.SettingsRefused` for them (``design_check: refuse``)
or prints them as warnings (``warn`` / ``off``, ``--allow-unsafe-design``).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

from .errors import SettingsRefused

#: Where the loop comes from without a model file (for messages).
RUN_LOOP = 'the rigid slider and PD of this run'


def _file_has_feedback(path: Path) -> bool | None:
    """Does the model file close the loop: a ``controller:`` (or a rigid_slider's PD
    with a non-zero gain)? A pickle alone is the map Δu → y as it is: None (unknown).
    """
    from ilc_model.model_file import PICKLE_SUFFIXES, PD_KEYS
    if path.suffix.lower() in PICKLE_SUFFIXES:
        return None
    import yaml
    doc = yaml.safe_load(path.read_text())
    if not isinstance(doc, Mapping):
        return None
    if 'rigid_slider' in doc:
        pd = doc.get('pd') or {}
        return any(float(pd.get(k, 0.0)) != 0.0 for k in PD_KEYS)
    return doc.get('controller') is not None


def plant_knowledge(learner: Mapping[str, Any], sim: Mapping[str, Any],
                    pd: Mapping[str, Any], dt: float) -> Any:
    """``settings_check.PlantKnowledge`` of one joint: its loop from the learner's
    ``model_file`` (ModelFileError when it cannot be read), else from ``sim`` and ``pd``
    (one joint's slider_sim and pd_controller values).
    """
    from ilc_model.model_file import (PD_KEYS, load_design_model, rigid_slider_document,
                                      rigid_slider_source)
    from ilc_controller.settings_check import PlantKnowledge
    if learner.get('model_file'):
        path = Path(str(learner['model_file']))
        return PlantKnowledge(load_design_model(path, dt), _file_has_feedback(path),
                              f'model file {path.name}')
    model = rigid_slider_source(rigid_slider_document(sim, pd), dt, False, RUN_LOOP)
    return PlantKnowledge(model, any(float(pd[k]) != 0.0 for k in PD_KEYS), RUN_LOOP)


def coupled_file_refusal(model_file: str, law: str, joints: list[str],
                         dt: float) -> str | None:
    """Why ``model_file`` ('' = the run's own, always fine) cannot be the model of law
    ``law`` for the several ``joints`` at ``dt`` [s]: not a coupled model file of those
    joints (``ilc_model.coupled_file``), or one that cannot be built.
    """
    if not model_file:
        return None
    from ilc_controller.joint_laws import joint_laws
    from ilc_controller.laws import LAW_SETTINGS, model_from_file
    from ilc_model.coupled_file import read_coupled
    from ilc_model.model_file import ModelFileError
    try:
        if read_coupled(model_file) is None:
            return (f'{model_file} is not a coupled model file (joints: ..., '
                    f'ilc_model.coupled_file), which law {law} needs for joints {joints}')
        settings = [LAW_SETTINGS[law]()] * len(joints)
        joint_laws(law, settings, joints, model_from_file(law, model_file, dt), dt, math.inf)
    except (ModelFileError, ValueError, OSError) as exc:
        return str(exc)
    return None


def _trial_length(traj: Mapping[str, Any], dt: float) -> int | None:
    """N of one joint's reference (None: it cannot be built; trajectory_server says why)."""
    from trajectory_server.trajectory_server_node import build_reference
    try:
        return int(build_reference({**traj, 'dt_s': dt}).n)
    except (ValueError, OSError, KeyError):
        return None


def settings_refusals(config: Any) -> list[str]:
    """One line per law setting of ``config`` (an ``ExperimentConfig``) that cannot work
    (``settings_check.check_settings``, per joint); empty when learning is off.
    """
    from ilc_controller.laws import MODEL_LAWS, settings_from_params
    from ilc_model.model_file import ModelFileError
    from ilc_controller.settings_check import LEARNER, check_settings
    from ilc_motion_common.params import joint_values

    from .experiment import node_specs
    _, eff = node_specs(config, Path('.'))
    learner = eff['ilc_learner']
    if config.pd_only or not learner.get('enabled', True):
        return []
    law, joints = str(learner['law']), [str(j) for j in learner['joint_names']]
    dt = float(eff['slider_sim']['dt_s'])
    several = len(joints) > 1 and law in MODEL_LAWS
    if several:   # the run gives a coupled model file (ilc_motion.design_model) without one
        why = coupled_file_refusal(str(learner.get('model_file') or ''), law, joints, dt)
        if why is not None:
            return [f'{LEARNER}model_file: {why}']
    limit = float(learner.get('current_limit_a', 0.0)) or math.inf
    overrides = config.nodes.get('ilc_learner', {})
    lines: list[str] = []
    for joint in joints:   # several joints: each joint's loop of this run
        values = {**joint_values(learner, joint), **({'model_file': ''} if several else {})}
        try:
            settings = settings_from_params(law, values)
        except ValueError as exc:
            lines.append(f'{LEARNER}{law}: {exc}')
            continue
        try:
            plant = plant_knowledge(values, joint_values(eff['slider_sim'], joint),
                                    joint_values(eff['pd_controller'], joint), dt)
        except (ModelFileError, ValueError, OSError) as exc:
            if law in MODEL_LAWS:
                lines.append(f'{LEARNER}model_file: {exc}')
                continue
            from ilc_controller.settings_check import PlantKnowledge
            plant = PlantKnowledge()
        n = _trial_length(joint_values(eff['trajectory_server'], joint), dt)
        for refusal in check_settings(law, settings, dt, n, plant, limit):
            if f'{joint}.{refusal.param}' in overrides:
                refusal = dataclasses.replace(refusal, prefix=f'{LEARNER}{joint}.')
            lines.append(refusal.line())
    return list(dict.fromkeys(lines))   # the same line once (joints sharing a value)


def run_reference(config: Any) -> Any:
    """The reference trajectory_server will build from ``config`` (an
    ``ExperimentConfig``): ``ReferenceArrays`` ((n_joints, N) arrays); ValueError or
    OSError naming the problem (a CSV's file, row and column; a profile's parameter).
    """
    from trajectory_server.trajectory_server_node import build_joint_references

    from .experiment import node_specs
    _, eff = node_specs(config, Path('.'))
    return build_joint_references(eff['trajectory_server'])[0]


def reference_refusals(config: Any) -> list[str]:
    """:func:`run_reference` built here, before any node: one line naming its problem,
    empty when it builds.
    """
    try:
        run_reference(config)
    except (ValueError, OSError) as exc:
        return [f'trajectory_server reference: {exc}']
    return []


def check_settings_first(config: Any, console: Any = None) -> None:
    """Before any node starts: raise SettingsRefused for a reference that cannot be
    built (:func:`reference_refusals`, always), and listing :func:`settings_refusals`
    when ``config.design_check`` is 'refuse', else print those as warnings.
    """
    bad_reference = reference_refusals(config)
    if bad_reference:
        raise SettingsRefused(bad_reference)
    lines = settings_refusals(config)
    if not lines:
        return
    if config.design_check == 'refuse':
        raise SettingsRefused(lines)
    if console is not None:
        from rich.markup import escape
        for line in lines:
            console.print(f'[yellow]warning: {escape(line)}[/] (--allow-unsafe-design)',
                          soft_wrap=True)
