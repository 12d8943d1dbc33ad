"""Design models from a user's YAML file (pure Python: python-control, numpy).

The file gives the plant (current [A] → position [m]) and, optionally, the
feedback controller (error e = r − y [m] → current [A]); the learning laws and
the analysis then use the closed loop Δu → y = P/(1 + C P) (the feed-forward is
added at the plant input). Without ``controller`` the plant model is used as the
map Δu → y as it is (a plant without feedback, or a loop the user closed already).

    plant:                       # a state-space model ...
      a: [[1.0, 0.001], [0.0, 0.99]]
      b: [[0.0], [0.019]]
      c: [[1.0, 0.0]]
      d: [[0.0]]
      dt: 0.001                  # sample time [s]; omit (or 0) for a continuous model
    controller:                  # ... or a transfer function (num, den: descending powers)
      num: [207.8]
      den: [1.0]
      dt: 0.001

A section may also be zeros, poles and gain (``zeros: [0.5]``, ``poles: [[0.9, 0.1],
[0.9, -0.1]]``, ``gain: 0.02``, optional ``dt``): each root a number or [re, im], complex
roots in conjugate pairs; the gain multiplies Π(s − z)/Π(s − p) (z for a discrete one).

Continuous models are converted by zero-order hold at the trial's sample time
(``control.c2d``); a discrete model's ``dt`` must equal the trial's. Errors (before
any trial): unknown keys, wrong shapes (the model must be SISO: b n×1, c 1×n, d 1×1),
non-finite entries, a sample time that differs from the trial's, an unstable
closed loop.

Pickled python-control models. A section may name a pickle of a ``control.StateSpace``
or ``control.TransferFunction`` (discrete or continuous, SISO) instead of giving its
numbers; the path is relative to the YAML file:

    plant:
      pickle: plant.pkl          # the plant, current [A] → position [m]
    controller:
      pickle: pd.pkl             # optional, as above

A ``model_file`` ending in ``.pkl`` / ``.pickle`` is the pickle alone, read as
``plant: {pickle: FILE}`` without a controller: the map Δu → y as it is (a closed
loop, or a plant without feedback). ``save_control_model(system, path)`` writes such
a pickle (python-control 0.10.2 cannot pickle a StateSpace with the standard
``pickle``: its ``__init__`` keeps lambdas, python-control issue #1162; this one is
rebuilt as ``control.ss(A, B, C, D, dt)`` on load).

The rigid slider and its PD, by their node parameters (the kind the orchestrator
writes into a run folder, ``design_model.yaml``, from the run's slider_sim and
pd_controller parameters when a model-based law has no ``model_file``):

    rigid_slider:                # slider_sim's rigid-plant parameters (RigidParams
      mass_kg: 0.39              # fields; an omitted one: its Table-1 default)
      coulomb_friction_n: 0.5
    pd:                          # the PD gains pd_controller uses (both required)
      kp_a_per_m: 207.8
      kd_as_per_m: 4.1

This kind keeps the Coulomb friction: ``model_source(path, dt, ltv=True)`` gives the
model linearised along every trial (LTV, ``pd_loop.FrictionLinearisation``),
``ltv=False`` and ``load_design_model`` the LTI loop (friction left out). Which one a
learning law takes is the law's business (``ilc_controller.laws.model_from_file``).

A measured frequency response (``ilc_model.frequency_response``, a ``.npz`` file
written by scripts/estimate_frequency_response.py) has no state space: the learning
laws refuse it (``model_source``, ``load_design_model``); ``load_analysis_model`` gives
it to the analysis for the frequency-domain checks.

Unpickling can run code: load only pickles you made or trust. The loader narrows
the risk without removing it: it resolves only the python-control and numpy names a
model needs (anything else, e.g. a function of ``os`` or a dill pickle, is refused
before it is called) and refuses an object that is not a StateSpace or a
TransferFunction.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .design_model import DesignModel
from .errors import ModelFileError
from .lti_section import control_system
from .model_pickle import PICKLE_SUFFIXES, load_control_pickle, save_control_model

__all__ = ['ModelFileError', 'load_design_model', 'design_model_from_mapping',
           'load_control_pickle', 'save_control_model', 'PICKLE_SUFFIXES', 'model_source',
           'rigid_slider_document', 'rigid_slider_source', 'write_rigid_slider_model',
           'PD_KEYS', 'load_analysis_model', 'rigid_slider_loop', 'load_loop',
           'loop_from_mapping', 'read_document']

#: The PD gains of a ``rigid_slider`` file: pd_controller's parameter names.
PD_KEYS = ('kp_a_per_m', 'kd_as_per_m')


def design_model_from_mapping(doc: Any, dt: float, where: str = 'model',
                              base: Path | None = None) -> DesignModel:
    """The closed-loop DesignModel Δu → y at sample time ``dt`` [s] from a parsed file
    (``base``: the folder pickles are named relative to).
    """
    import control
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ModelFileError(f'dt must be finite and > 0, got {dt!r}')
    if not isinstance(doc, Mapping):
        raise ModelFileError(f'{where}: top level must be a mapping with plant[, controller]')
    from .mimo_file import refuse_mimo
    refuse_mimo(doc, where)
    unknown = sorted(set(doc) - {'plant', 'controller'})
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} (known: controller, plant; or '
                             'rigid_slider, pd)')
    if 'plant' not in doc:
        raise ModelFileError(f'{where}: missing plant')
    plant = control_system(f'{where}: plant', doc['plant'], dt, base)
    loop = plant
    if doc.get('controller') is not None:
        ctrl = control_system(f'{where}: controller', doc['controller'], dt, base)
        loop = control.feedback(plant, ctrl, sign=-1)
        if isinstance(loop, control.TransferFunction):
            loop = control.minreal(loop, verbose=False)
    ss = control.ss(loop)
    a, b, c, d = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)) or not np.all(np.isfinite(c)):
        raise ModelFileError(f'{where}: the closed loop has non-finite entries')
    poles = np.linalg.eigvals(a) if a.size else np.zeros(0)
    if poles.size and np.max(np.abs(poles)) >= 1.0:
        raise ModelFileError(
            f'{where}: the closed loop is not stable (largest pole magnitude '
            f'{float(np.max(np.abs(poles))):.6g} >= 1 at dt = {dt:g} s); learning needs a stable '
            'loop: add or fix the controller')
    return DesignModel(a, b.reshape(-1), c.reshape(-1), float(d.reshape(-1)[0]), dt,
                       name=f'{where} closed loop' if 'controller' in doc else where)


def read_mimo(path: str | Path) -> Any:
    """The parsed MIMO plant document (``mimo_file``) of the model file ``path``, None
    for another kind.
    """
    from .frequency_response import FREQUENCY_RESPONSE_SUFFIX
    from .mimo_file import is_mimo
    p = Path(path)
    if p.suffix.lower() in (*PICKLE_SUFFIXES, FREQUENCY_RESPONSE_SUFFIX):
        return None
    doc = read_document(p)
    return doc if is_mimo(doc) else None


def read_document(p: Path) -> Any:
    """The parsed YAML of model file ``p`` (ModelFileError naming it when unreadable)."""
    import yaml
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ModelFileError(f'model file {p}: cannot read it: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ModelFileError(f'model file {p}: not valid YAML: {exc}') from None


def model_source(path: str | Path, dt: float, ltv: bool = False, who: str = 'a law') -> Any:
    """The design model in the model file ``path`` for trials at ``dt`` [s]: a
    ``rigid_slider`` file gives its PD loop (``ltv``: linearised along every trial, a
    ``FrictionLinearisation``; else the LTI loop), every other kind its ``DesignModel``.
    ``who`` names the user of the model in the refusal of a frequency response.
    """
    p = Path(path)
    _refuse_frequency_response(p, who)
    if p.suffix.lower() not in PICKLE_SUFFIXES:
        doc = read_document(p)
        if isinstance(doc, Mapping) and 'rigid_slider' in doc:
            return rigid_slider_source(doc, dt, ltv, f'model file {p}')
    return load_design_model(p, dt)


def _refuse_frequency_response(p: Path, who: str) -> None:
    from .frequency_response import FREQUENCY_RESPONSE_SUFFIX
    if p.suffix.lower() == FREQUENCY_RESPONSE_SUFFIX:
        raise ModelFileError(
            f'model file {p} is a measured frequency response: it has no state space (A, B, '
            f'C, D), which {who} needs; use it for the frequency-domain checks '
            '(analyze_convergence.py --true-model-file), and a state-space or transfer-'
            'function model file for the law')


def load_analysis_model(path: str | Path, dt: float, ltv: bool = False) -> Any:
    """A model for the analysis: a ``FrequencyResponse`` for a measured ``.npz`` (its dt
    checked against ``dt`` [s]), else ``model_source(path, dt, ltv)``.
    """
    from .frequency_response import FREQUENCY_RESPONSE_SUFFIX, load_frequency_response
    p = Path(path)
    if p.suffix.lower() == FREQUENCY_RESPONSE_SUFFIX:
        try:
            frf = load_frequency_response(p)
            frf.check_dt(dt)
        except ValueError as exc:
            raise ModelFileError(str(exc)) from None
        return frf
    return model_source(p, dt, ltv, 'the analysis')


def rigid_slider_source(doc: Mapping[str, Any], dt: float, ltv: bool = False,
                        where: str = 'model') -> Any:
    """The design model of a parsed ``rigid_slider`` document (module docstring): its
    plant and PD closed, LTI, or with ``ltv`` linearised along every trial.
    """
    from .pd_loop import FrictionLinearisation, closed_loop_lti
    plant, kp, kd = rigid_slider_loop(doc, where)
    try:
        if ltv:
            return FrictionLinearisation(plant, dt, kp, kd)
        return closed_loop_lti(plant, dt, kp, kd)
    except ValueError as exc:
        raise ModelFileError(f'{where}: {exc}') from None


def rigid_slider_loop(doc: Mapping[str, Any], where: str = 'model') -> tuple[Any, float, float]:
    """(LinearFrictionPlant.rigid, Kp [A/m], Kd [A·s/m]) of a ``rigid_slider`` file."""
    from dataclasses import fields
    from .slider import LinearFrictionPlant, RigidParams
    unknown = sorted(set(doc) - {'rigid_slider', 'pd'})
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} (known: pd, rigid_slider)')
    rigid = doc['rigid_slider'] if doc['rigid_slider'] is not None else {}
    pd = doc.get('pd')
    names = [f.name for f in fields(RigidParams)]
    if not isinstance(rigid, Mapping) or not isinstance(pd, Mapping):
        raise ModelFileError(f'{where}: rigid_slider ({", ".join(names)}) and pd '
                             f'({", ".join(PD_KEYS)}) must be mappings')
    for section, allowed, needed in (('rigid_slider', names, ()), ('pd', PD_KEYS, PD_KEYS)):
        keys = set(doc[section] or {})
        if keys - set(allowed):
            raise ModelFileError(f'{where}: {section}: unknown keys {sorted(keys - set(allowed))} '
                                 f'(known: {", ".join(allowed)})')
        if set(needed) - keys:
            raise ModelFileError(f'{where}: {section}: missing {sorted(set(needed) - keys)}')
    values = {}
    for section, key in [('rigid_slider', k) for k in rigid] + [('pd', k) for k in PD_KEYS]:
        value = doc[section][key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise ModelFileError(f'{where}: {section}.{key} must be a finite number, got '
                                 f'{value!r}')
        values[key] = float(value)
    try:
        plant = LinearFrictionPlant.rigid(RigidParams(**{k: values[k] for k in rigid}))
    except ValueError as exc:
        raise ModelFileError(f'{where}: rigid_slider: {exc}') from None
    kp, kd = values[PD_KEYS[0]], values[PD_KEYS[1]]
    if kp < 0.0 or kd < 0.0:
        raise ModelFileError(f'{where}: pd gains must be >= 0, got {kp!r}, {kd!r}')
    return plant, kp, kd


def rigid_slider_document(slider_params: Mapping[str, Any],
                          pd_params: Mapping[str, Any]) -> dict[str, Any]:
    """A ``rigid_slider`` model document from slider_sim's parameters (the RigidParams
    fields, same names) and pd_controller's (``PD_KEYS``); other keys are ignored.
    """
    from dataclasses import fields
    from .slider import RigidParams
    return {'rigid_slider': {f.name: float(slider_params[f.name]) for f in fields(RigidParams)},
            'pd': {k: float(pd_params[k]) for k in PD_KEYS}}


def write_rigid_slider_model(path: str | Path, slider_params: Mapping[str, Any],
                             pd_params: Mapping[str, Any]) -> Path:
    """Write ``rigid_slider_document`` as a YAML model file at ``path``."""
    import yaml
    out = Path(path)
    out.write_text('# design model: the rigid slider and the PD of this run '
                   '(ilc_model.model_file)\n'
                   + yaml.safe_dump(rigid_slider_document(slider_params, pd_params),
                                    sort_keys=False))
    return out


def load_design_model(path: str | Path, dt: float) -> DesignModel:
    """Read the model file ``path`` (module docstring: YAML, or a pickle ending in
    ``PICKLE_SUFFIXES``) for trials at ``dt`` [s] (a ``rigid_slider`` file: its LTI loop,
    friction left out).
    """
    p = Path(path)
    _refuse_frequency_response(p, 'a design model')
    if p.suffix.lower() in PICKLE_SUFFIXES:
        return design_model_from_mapping({'plant': {'pickle': str(p)}}, dt,
                                         where=f'model file {p}')
    doc = read_document(p)
    if isinstance(doc, Mapping) and 'rigid_slider' in doc:
        return rigid_slider_source(doc, dt, False, f'model file {p}')
    return design_model_from_mapping(doc, dt, where=f'model file {p}', base=p.parent)


def loop_from_mapping(doc: Any, dt: float, where: str = 'model',
                      base: Path | None = None) -> Any:
    """The ``loop.FeedbackLoop`` (trial maps Δu → y, Δu → u_fb and the trial without
    learning) of a parsed model document at ``dt`` [s]: plant and controller, or a
    ``rigid_slider`` document's PD loop (friction left out). ModelFileError as
    ``design_model_from_mapping``.
    """
    from .loop import FeedbackLoop
    from .pd_loop import sampled_closed_loop
    if isinstance(doc, Mapping) and 'rigid_slider' in doc:
        plant, kp, kd = rigid_slider_loop(doc, where)
        return FeedbackLoop.from_pd_loop(sampled_closed_loop(plant, dt, kp, kd),
                                         name=f'{where}: rigid slider and PD')
    to_y = design_model_from_mapping(doc, dt, where, base)   # every check, the stability too
    plant = control_system(f'{where}: plant', doc['plant'], dt, base)
    ctrl = None
    if doc.get('controller') is not None:
        ctrl = control_system(f'{where}: controller', doc['controller'], dt, base)
    return FeedbackLoop.from_systems(plant, ctrl, dt, name=to_y.name)


def load_loop(path: str | Path, dt: float) -> Any:
    """``loop_from_mapping`` of the model file ``path`` (YAML or a pickle, module
    docstring) for trials at ``dt`` [s]; a measured frequency response is refused.
    """
    p = Path(path)
    _refuse_frequency_response(p, 'a trial simulation')
    if p.suffix.lower() in PICKLE_SUFFIXES:
        return loop_from_mapping({'plant': {'pickle': str(p)}}, dt, where=f'model file {p}')
    return loop_from_mapping(read_document(p), dt, where=f'model file {p}', base=p.parent)
