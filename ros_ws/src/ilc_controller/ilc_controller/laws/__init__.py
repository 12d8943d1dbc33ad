"""Learning laws of the ILC learner (pure numpy / scipy, no rclpy).

One interface (``base.LearningLaw``): ``update(delta_u, trial) -> Δu_{k+1}`` [A],
projected onto |Δu| <= current_limit_a, with ``limit_active``. Laws:

- ``pd_type``: the paper's PD-type law (``pd_type.PDTypeLaw``: ``ilc.pd_type_update``, unchanged);
- ``norm_optimal``: Amann-Owens-Rogers norm-optimal ILC, O(N) Riccati two-pass;
- ``gradient``: adjoint ILC, β from the model's norm;
- ``inverse``: stable model inverse (exact, non-minimum-phase zeros by stable
  inversion; ZPETC near the unit circle) with a zero-phase Q-filter;
- ``model_free``: time-reversal gradient estimate from an extra excitation trial;
- ``mimo_norm_optimal``: norm-optimal on the coupled MIMO model of all joints
  (``ilc_model.mimo_model``), O(N·n³) Riccati; one joint: the LTI norm-optimal law;
- ``mimo_gradient``: gradient (adjoint) ILC on the coupled MIMO model, O(N·n²) per
  update, weights per joint;
- ``mimo_inverse``: the exact inverse of the coupled MIMO model (a state recursion,
  O(N·n²)) with a zero-phase Q-filter; refused for a non-square model, a singular first
  Markov parameter or a zero on or outside the unit circle;
- ``constrained``: norm-optimal with hard input, input-rate and error-tube limits, one
  sparse QP per iteration (OSQP, state-space form).

``make_law(name, settings, model, dt, current_limit_a)`` builds one; ``settings``
is the law's settings dataclass (``LAW_SETTINGS[name]``), ``model`` a
``DesignModel``, a ``ModelSource`` (e.g. ``FrictionLinearisation``: the LTV model
rebuilt along every trial) or None for the model-free laws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ilc_model.coupled_file import (coupled_joint_names, coupled_model, joint_documents,
                                    read_coupled)
from ilc_model.loop import FeedbackLoop
from ilc_model.mimo_file import mimo_file_model
from ilc_model.model_file import (load_loop, loop_from_mapping, model_source, read_mimo,
                                  rigid_slider_source)
from ilc_model.pd_loop import FrictionLinearisation, closed_loop_lti, sampled_closed_loop

from ..ilc import ILCSettings
from .base import LearningLaw
from .constrained import ConstrainedILC, ConstrainedSettings, loop_model
from .gradient import GradientILC, GradientSettings
from .inverse import InverseILC, InverseSettings
from .mimo_gradient import MimoGradientILC, MimoGradientSettings
from .mimo_inverse import MimoInverseILC, MimoInverseSettings
from .mimo_norm_optimal import MimoNormOptimalILC, MimoNormOptimalSettings
from .model_free import ModelFreeILC, ModelFreeSettings
from .norm_optimal import NormOptimalILC, NormOptimalSettings
from .pd_type import PDTypeLaw

__all__ = ['multi_joint_refusal', 'LAWS', 'LAW_SETTINGS', 'MODEL_LAWS', 'LTV_LAWS',
           'make_law', 'law_class', 'default_model', 'JointModels', 'model_from_file',
           'document_model',
           'needs_excitation', 'settings_from_params', 'param_name',
           'LearningLaw', 'PDTypeLaw', 'NormOptimalILC', 'NormOptimalSettings', 'GradientILC',
           'GradientSettings', 'InverseILC', 'InverseSettings', 'ModelFreeILC',
           'ModelFreeSettings', 'MimoNormOptimalILC', 'MimoNormOptimalSettings',
           'ConstrainedILC', 'ConstrainedSettings', 'MIMO_LAWS', 'MimoGradientILC',
           'MimoGradientSettings', 'MimoInverseILC', 'MimoInverseSettings']

LAW_SETTINGS: dict[str, type] = {
    'pd_type': ILCSettings,
    'norm_optimal': NormOptimalSettings,
    'gradient': GradientSettings,
    'inverse': InverseSettings,
    'model_free': ModelFreeSettings,
    'mimo_norm_optimal': MimoNormOptimalSettings,
    'constrained': ConstrainedSettings,
    'mimo_gradient': MimoGradientSettings,
    'mimo_inverse': MimoInverseSettings,
}
LAWS = tuple(LAW_SETTINGS)
#: laws that need a design model
MODEL_LAWS = ('norm_optimal', 'gradient', 'inverse', 'mimo_norm_optimal', 'constrained',
              'mimo_gradient', 'mimo_inverse')
#: laws that learn all joints at once on the coupled model (``ilc_model.mimo_model``)
MIMO_LAWS = ('mimo_norm_optimal', 'mimo_gradient', 'mimo_inverse')
#: laws that take the slider's model linearised along every trial (LTV) where it has one
LTV_LAWS = ('norm_optimal',)
#: The class of each law (its ``needs_excitation`` flag: the one home of which laws
#: need an extra excitation trial before each update).
_LAW_CLASSES: dict[str, type[LearningLaw]] = {
    'pd_type': PDTypeLaw, 'norm_optimal': NormOptimalILC, 'gradient': GradientILC,
    'inverse': InverseILC, 'model_free': ModelFreeILC,
    'mimo_norm_optimal': MimoNormOptimalILC, 'constrained': ConstrainedILC,
    'mimo_gradient': MimoGradientILC, 'mimo_inverse': MimoInverseILC,
}


def multi_joint_refusal(name: str, joints: Any, model_file: str = '') -> str | None:
    """Why the learner cannot run law ``name`` for the joints ``joints`` with its
    ``model_file`` (None: it can): a model-based law for several joints needs a coupled
    model file (``ilc_model.coupled_file``: the MIMO laws learn all joints at once on
    the coupled model, the others each joint on its own).
    """
    joints = list(joints)
    if len(joints) <= 1 or name not in MODEL_LAWS or model_file:
        return None
    return (f'law {name} for several joints (joint_names {joints}) needs their coupled model '
            'file (model_file, ilc_model.coupled_file; scripts/run_experiment.py writes one '
            "from the run's parameters); without one use law pd_type (or model_free), the "
            'decoupled laws with per-joint gains (<joint>.kp, <joint>.kd_s, ...)')


def law_class(name: str) -> type[LearningLaw]:
    """The class of law ``name`` (ValueError for an unknown law)."""
    if name not in _LAW_CLASSES:
        raise ValueError(f'law must be one of {list(LAWS)}, got {name!r}')
    return _LAW_CLASSES[name]


def needs_excitation(name: str) -> bool:
    """Law ``name`` needs an EXCITATION trial before each update (model_free): the
    experiment plan alternates ILC and EXCITATION trials for it. ValueError for an
    unknown law.
    """
    return bool(law_class(name).needs_excitation)


def default_model(name: str, plant: Any, dt: float, pd_kp: float, pd_kd: float) -> Any:
    """The design model of law ``name`` from a ``LinearFrictionPlant`` and the PD gains:
    ``LTV_LAWS``: friction linearised along every trial (``FrictionLinearisation``);
    the other ``MODEL_LAWS``: the LTI closed loop (Coulomb friction left out); others: None.
    ``constrained``: the loop with the PD's reply too (``constrained.LoopModel``), so
    that its limit bounds the total current u_ff + u_fb.
    """
    if name in LTV_LAWS:
        return FrictionLinearisation(plant, dt, pd_kp, pd_kd)
    if name == 'constrained':
        return loop_model(FeedbackLoop.from_pd_loop(sampled_closed_loop(plant, dt, pd_kp,
                                                                        pd_kd)))
    if name in MODEL_LAWS:
        return closed_loop_lti(plant, dt, pd_kp, pd_kd)
    return None


def model_from_file(name: str, path: Any, dt: float) -> Any:
    """The design model of law ``name`` from the model file ``path`` for trials at ``dt``
    [s] (``ilc_model.model_file``): a ``rigid_slider`` file LTV for ``LTV_LAWS``;
    ``constrained``: the file's loop with its controller's reply (``constrained.LoopModel``;
    a plant without a controller: its DesignModel). A coupled model file
    (``ilc_model.coupled_file``): its ``MimoModel`` for the ``MIMO_LAWS``, for the others
    each joint's model (``JointModels``, as a ``rigid_slider`` file's). A MIMO plant
    file (``ilc_model.mimo_file``): its ``MimoModel``, for the ``MIMO_LAWS`` only.
    """
    coupled = read_coupled(path)
    if coupled is not None:
        where = f'model file {path}'
        if name in MIMO_LAWS:
            return coupled_model(coupled, dt, where)
        return JointModels(coupled_joint_names(coupled, where), tuple(
            document_model(name, doc, dt, f'{where}: joint {joint}') for joint, doc in
            zip(coupled_joint_names(coupled, where), joint_documents(coupled, where))))
    mimo = read_mimo(path)
    if mimo is not None:
        if name not in MIMO_LAWS:
            raise ValueError(f'model file {path} is a MIMO plant (mimo_plant): law {name} '
                             f'takes a one-joint model; use one of {list(MIMO_LAWS)}')
        return mimo_file_model(mimo, dt, f'model file {path}')
    if name == 'constrained':
        return loop_model(load_loop(path, dt))
    return model_source(path, dt, ltv=name in LTV_LAWS, who=f'law {name!r}')


def document_model(name: str, doc: Any, dt: float, where: str) -> Any:
    """Law ``name``'s model of one joint's ``rigid_slider`` document (``model_from_file``,
    the design study): LTV for ``LTV_LAWS``; ``constrained``: the loop with the PD's reply
    (``constrained.LoopModel``, its limit on the total current).
    """
    if name == 'constrained':
        return loop_model(loop_from_mapping(doc, dt, where))
    return rigid_slider_source(doc, dt, name in LTV_LAWS, where)


@dataclass(frozen=True)
class JointModels:
    """The design model of each joint ``joint_names`` (in order): a one-joint law on
    several joints, one instance per joint (``joint_laws.joint_laws``).
    """

    joint_names: tuple[str, ...]
    models: tuple[Any, ...]


def make_law(name: str, settings: Any, model: Any, dt: float,
             current_limit_a: float = math.inf) -> LearningLaw:
    """The learning law ``name`` (one of ``LAWS``) with its settings dataclass."""
    if name not in LAW_SETTINGS:
        raise ValueError(f'law must be one of {list(LAWS)}, got {name!r}')
    want: Any = LAW_SETTINGS[name]   # Any: isinstance(settings, type) would narrow to object
    if not isinstance(settings, want):
        raise ValueError(f'law {name!r} needs {want.__name__} settings, got '
                         f'{type(settings).__name__}')
    if name in MODEL_LAWS and model is None:
        raise ValueError(f'law {name!r} needs a design model')
    if name == 'pd_type':
        return PDTypeLaw(settings, dt, current_limit_a)
    if name == 'model_free':
        return ModelFreeILC(settings, dt, current_limit_a)
    return _LAW_CLASSES[name](settings, model, dt, current_limit_a)  # type: ignore[call-arg]


def param_name(law: str, field: str) -> str:
    """The learner parameter of settings field ``field`` of law ``law``: pd_type's fields
    by their own name, another law's as ``<law>_<field>`` (the one home of the rule).
    """
    return field if law == 'pd_type' else f'{law}_{field}'


def settings_from_params(name: str, params: dict[str, Any]) -> Any:
    """Settings of law ``name`` from the learner's parameters (``param_name`` of each
    field). Raises ValueError naming the field.
    """
    if name not in LAW_SETTINGS:
        raise ValueError(f'law must be one of {list(LAWS)}, got {name!r}')
    import dataclasses
    cls = LAW_SETTINGS[name]
    return cls(**{f.name: params[param_name(name, f.name)] for f in dataclasses.fields(cls)})
