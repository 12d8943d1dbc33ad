"""The learner's configuration from parameter values (pure Python, no rclpy): the one
place the learners' settings are built (ilc_learner, jtc_learner, learn_from_bag).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from ilc_controller.divergence import DivergenceSettings
from ilc_controller.laws import multi_joint_refusal, settings_from_params
from ilc_motion_common.params import joint_values

__all__ = ['LearnerConfig', 'learner_config', 'GUARD_FIELDS']

#: The divergence guard's settings, each the parameter ``divergence_<field>``.
GUARD_FIELDS = ('patience', 'bound_m', 'bound_factor', 'tolerance', 'unfreeze_after_trials',
                'unfreeze_margin', 'max_unfreezes')


@dataclass(frozen=True)
class LearnerConfig:
    """What the learner does: the law and its settings per joint (in ``joints``
    order), learning on / off, resume from the store, the |Δu| limit (inf = none), the
    divergence guard and the design model file ('' = the adapter's default model).
    """

    law: str
    settings: tuple[Any, ...]
    joints: tuple[str, ...]
    enabled: bool = True
    resume: bool = True
    current_limit: float = math.inf
    guard: DivergenceSettings = field(default_factory=DivergenceSettings)
    model_file: str = ''


def learner_config(params: Mapping[str, Any]) -> LearnerConfig:
    """The config from parameter values (``declare_parameters``' result or the specs'
    defaults with overrides; per-joint ``<joint>.<name>`` applied): the one place the
    learners' settings are built. ValueError naming what is wrong.
    """
    joints = tuple(params['joint_names'])
    law = str(params['law'])
    refusal = multi_joint_refusal(law, joints, str(params.get('model_file', '')))
    if refusal is not None:
        raise ValueError(refusal)
    settings = tuple(settings_from_params(law, joint_values(params, j)) for j in joints)
    guard = DivergenceSettings(*(params[f'divergence_{f}'] for f in GUARD_FIELDS))
    limit = float(params.get('current_limit_a', 0.0))
    return LearnerConfig(law, settings, joints, bool(params.get('enabled', True)),
                         bool(params.get('resume', True)), limit if limit > 0.0 else math.inf,
                         guard, str(params.get('model_file', '')))
