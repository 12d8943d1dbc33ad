"""The parameters of jtc_learner and scripts/learn_from_bag.py (their ParamSpecs), in a
module without rclpy: the learning law's parameters are ilc_learner's
(:mod:`ilc_controller.learner_params`, the one home of their defaults), with the
effort units of a JTC (N, N·s/m) in their descriptions; the rest is the JTC trial's.
"""
from __future__ import annotations

import dataclasses

from ilc_controller.laws import needs_excitation
from ilc_controller.learner_params import PARAMETERS as LEARNER_PARAMETERS
from ilc_controller.resample import METHODS, STAMP_GRIDS
from ilc_motion_common import jtc_topics
from ilc_motion_common.driver_inputs import REAL_DRIVER_SPEC
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC
from ilc_motion_common.params import ParamSpec

__all__ = ['PARAMETERS', 'LAW_PARAMETERS', 'JTC_LAWS', 'GAIN_PARAMETERS',
           'RESAMPLE_PARAMETERS']

#: Laws a JTC learner runs (not those that need an EXCITATION trial: no plan here).
_LAW_SPEC = next(s for s in LEARNER_PARAMETERS if s.name == 'law')
JTC_LAWS = tuple(law for law in _LAW_SPEC.choices or () if not needs_excitation(law))
#: ilc_learner parameters a JTC learner has no use for.
_NOT_JTC = frozenset({'enabled', 'current_limit_a', 'resume', 'max_command_miss_fraction',
                      'storage_dir', KEY_PARAM_SPEC.name})
#: Descriptions in the JTC's units.
_JTC_TEXT = {
    'learning_signal': "'feedback': s = p·e + d·ė, the JTC's PD output rebuilt with jtc_p, "
                       "jtc_d (paper eq. 16); 'error': s = e",
    'kp': 'proportional learning gain (1 for feedback; N/m for error)',
    'kd_s': 'derivative learning gain [s] for feedback (N·s/m for error)',
    'law': 'learning law (ilc_controller.laws); the model-based ones need model_file',
    'model_file': "design model file (YAML or pickle, ilc_model.model_file) of the "
                  "robot's closed loop, Δu in N, for norm_optimal / gradient / inverse",
}


def _jtc_spec(spec: ParamSpec) -> ParamSpec:
    text = _JTC_TEXT.get(spec.name, spec.description)
    if spec.name == 'law':
        return dataclasses.replace(spec, description=text, choices=JTC_LAWS)
    return dataclasses.replace(spec, description=text)


#: The learning law's parameters (ilc_learner's, but model_free's and the graph's).
LAW_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    _jtc_spec(s) for s in LEARNER_PARAMETERS
    if s.name not in _NOT_JTC and not s.name.startswith('model_free_')
    and s.name != 'joint_names')
#: The JTC's feedback gains (to rebuild its PD output): no default is the robot's.
GAIN_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('jtc_p', jtc_topics.DEFAULT_GAIN_P_N_PER_M, "the JTC's gains.<joint>.p [N/m] "
              "(to rebuild its PD output; default: jtc_sim's)", 0.0, 1e9, per_joint=True),
    ParamSpec('jtc_d', jtc_topics.DEFAULT_GAIN_D_NS_PER_M, "the JTC's gains.<joint>.d "
              "[N·s/m] (default: jtc_sim's)", 0.0, 1e9, per_joint=True),
)
#: Resampling /joint_states onto the reference grid.
RESAMPLE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('max_gap_s', 0.02, 'longest allowed gap in the samples and missing head '
              'or tail [s]', 1e-6, 60.0),
    ParamSpec('resample_method', 'linear', 'position interpolation onto the reference '
              "grid: 'linear' or 'hermite'", choices=METHODS),
    ParamSpec('stamp_grid', 'auto', "'driver': the samples are on the driver's regular "
              'clock, estimated from the jittered stamps (dropped samples skip a tick); '
              "'stamps': the stamps are the sample times; 'auto': the driver's clock "
              'where it explains the positions (Δy ≈ v·Δt) better', choices=STAMP_GRIDS),
    ParamSpec('release_s', 0.2, 'the release point (effort ramps to 0) comes this long '
              "after the reference's last point [s] (0 = none)", 0.0, 60.0),
)

#: Parameters of jtc_learner: the one home of their defaults (config/jtc_learner.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    next(s for s in LEARNER_PARAMETERS if s.name == 'joint_names'),
    ParamSpec('controller_name', jtc_topics.DEFAULT_CONTROLLER, 'the JTC: trials go to '
              '<controller_name>/joint_trajectory'),
    ParamSpec('iterations', 5, 'ILC iterations after the PD-only trial 0', 0, 1_000_000),
    *LAW_PARAMETERS,
    *GAIN_PARAMETERS,
    ParamSpec('start_delay_s', 2.0, 'a trial starts this long after it is sent [s]',
              0.01, 60.0),
    ParamSpec('settle_s', 1.0, 'the next trial starts at least this long after the '
              'release point [s]', 0.0, 600.0),
    ParamSpec('margin_s', 0.05, "record /joint_states this long past the reference's "
              'end [s]', 0.0, 60.0),
    ParamSpec('wait_s', 10.0, 'learn from what arrived this long past the recording '
              'window at the latest (normally a joint_states stamped past it ends the '
              'recording) [s]', 0.0, 600.0),
    *RESAMPLE_PARAMETERS,
    ParamSpec('max_refusals', 3, 'trials refused in a row before giving up', 1, 1000),
    ParamSpec('storage_dir', '', "directory of the trial store ('' = no storage)"),
    KEY_PARAM_SPEC,
    REAL_DRIVER_SPEC,
)
