"""The parameters of pd_controller (its ParamSpecs), the one home of their defaults,
ranges and descriptions, and the trial logic built from their values: a module without
rclpy, so that the experiment's CLI, the numpy twin of the node and the tests read them
without ROS (``pd_controller_node`` declares them).
"""
from __future__ import annotations

import math
from typing import Any

from ilc_controller.lffc import LFFCSettings, MRASFeedforward
from ilc_controller.pd import PDController
from ilc_controller.trial_controller import TrialController
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC
from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
from ilc_motion_common.params import JOINT_NAMES_SPEC, ParamSpec, joint_values

__all__ = ['PARAMETERS', 'build_trial_controller']

_LFFC = LFFCSettings()  # the LFFC defaults (ilc_controller.lffc)

#: Parameters of pd_controller: the one home of their defaults (config/pd_controller.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    JOINT_NAMES_SPEC,
    ParamSpec('kp_a_per_m', 207.8, 'proportional gain Kp [A/m]', 0.0, 1e9, per_joint=True),
    ParamSpec('kd_as_per_m', 4.10, 'derivative gain Kd [A·s/m]', 0.0, 1e9, per_joint=True),
    ParamSpec('lffc_gain_acceleration', _LFFC.gain_acceleration,
              'LFFC adaptation gain γ_a of the normalised acceleration parameter [1/s] '
              '(0 freezes it)', 0.0, 1e9, per_joint=True),
    ParamSpec('lffc_gain_velocity', _LFFC.gain_velocity,
              'LFFC adaptation gain γ_b of the normalised viscous parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_gain_coulomb', _LFFC.gain_coulomb,
              'LFFC adaptation gain γ_c of the Coulomb parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_gain_bias', _LFFC.gain_bias,
              'LFFC adaptation gain γ_d of the constant (bias) parameter [1/s]', 0.0, 1e9,
              per_joint=True),
    ParamSpec('lffc_acceleration_scale_mps2', _LFFC.acceleration_scale_mps2,
              'LFFC regressor scale r̈_s: typical reference acceleration [m/s²]', 1e-9, 1e9,
              per_joint=True),
    ParamSpec('lffc_velocity_scale_mps', _LFFC.velocity_scale_mps,
              'LFFC regressor scale ṙ_s: typical reference velocity [m/s]', 1e-9, 1e9,
              per_joint=True),
    ParamSpec('lffc_coulomb_slope_s_per_m', _LFFC.coulomb_slope_s_per_m,
              'slope of the LFFC Coulomb regressor tanh(slope·ṙ) [s/m] (paper eq. 1: 1000)',
              1e-9, 1e9, per_joint=True),
    ParamSpec('lffc_publish_every', 100, 'samples between lffc/parameters messages in an '
              'LFFC trial (one more at its end)', 1, 1_000_000_000),
    ParamSpec('current_limit_a', DEFAULT_CURRENT_LIMIT_A, 'refuse a feed-forward with '
              "|Δu| above this motor current [A] (the drive limit, as slider_sim's; "
              '0 = none)', 0.0, 1e9),
    KEY_PARAM_SPEC,
)


def build_trial_controller(p: dict[str, Any]) -> TrialController:
    """The trial logic (PD, LFFC, feed-forward, fault rules, trial signals; pure numpy)
    from declared parameter values: one PD law and one LFFC per joint of
    ``joint_names`` (ValueError on bad gains). The numpy twin of pd_controller.
    """
    per_joint: list[dict[str, Any]] = [joint_values(p, j) for j in p[JOINT_NAMES_SPEC.name]]
    lffcs = [MRASFeedforward(LFFCSettings(
        gain_acceleration=q['lffc_gain_acceleration'],
        gain_velocity=q['lffc_gain_velocity'],
        gain_coulomb=q['lffc_gain_coulomb'],
        gain_bias=q['lffc_gain_bias'],
        acceleration_scale_mps2=q['lffc_acceleration_scale_mps2'],
        velocity_scale_mps=q['lffc_velocity_scale_mps'],
        coulomb_slope_s_per_m=q['lffc_coulomb_slope_s_per_m'])) for q in per_joint]
    pds = [PDController(q['kp_a_per_m'], q['kd_as_per_m']) for q in per_joint]
    return TrialController(pds, lffcs, p['current_limit_a'] or math.inf,
                           tuple(p[JOINT_NAMES_SPEC.name]))
