"""The parameters of ilc_learner (its ParamSpecs): the one home of their defaults,
ranges and descriptions, in a module without rclpy so that the experiment's CLI and the
analysis read them without ROS (``ilc_learner_node`` declares them).
"""
from __future__ import annotations

from ilc_controller.divergence import DivergenceSettings
from ilc_controller.ilc import ILCSettings
from ilc_controller.laws import (LAWS, ConstrainedSettings, GradientSettings, InverseSettings,
                                 MimoGradientSettings, MimoInverseSettings,
                                 MimoNormOptimalSettings,
                                 ModelFreeSettings,
                                 NormOptimalSettings)
from ilc_controller.laws.inverse import NMP_METHODS
from ilc_motion_common.command_timing import DEFAULT_MAX_MISS_FRACTION
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC
from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
from ilc_motion_common.params import JOINT_NAMES_SPEC, ParamSpec

__all__ = ['PARAMETERS', 'WIRED_LAWS']

#: Laws the learner runs (model_free with the plan's EXCITATION trials).
WIRED_LAWS = LAWS

_ILC, _GUARD = ILCSettings(), DivergenceSettings()  # the law's and the guard's defaults

#: Parameters of ilc_learner: the one home of their defaults (config/ilc_learner.yaml
#: is a template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    JOINT_NAMES_SPEC,
    ParamSpec('enabled', True, 'learn (true) or keep Δu = 0, PD only (false)'),
    ParamSpec('learning_signal', _ILC.learning_signal, "learning signal s_k: "
              "'feedback' (PD output u_fb, paper eq. 16) or 'error' (e = r − y)",
              choices=('feedback', 'error')),
    ParamSpec('kp', _ILC.kp, 'proportional learning gain (1 for feedback; A/m for '
              'error)', -1e9, 1e9, per_joint=True),
    ParamSpec('kd_s', _ILC.kd_s, 'derivative learning gain [s] for feedback (A·s/m for '
              'error); paper: m/(km·Kd)', -1e9, 1e9, per_joint=True),
    ParamSpec('lead_samples', _ILC.lead_samples, 'phase lead λ of the learning '
              'operator [samples]', 0, 100000, per_joint=True),
    ParamSpec('q_cutoff_hz', _ILC.q_cutoff_hz, 'zero-phase Butterworth Q-filter cut-off [Hz] '
              '(0 = no Q-filter; below Nyquist)', 0.0, 1e9, per_joint=True),
    ParamSpec('q_order', _ILC.q_order, 'Butterworth order of one Q-filter pass', 1, 10,
              per_joint=True),
    ParamSpec('law', 'pd_type', 'learning law: pd_type (paper eq. 14-23), norm_optimal, '
              'gradient, inverse, model_free, mimo_norm_optimal, constrained, mimo_gradient, '
              'mimo_inverse '
              '(ilc_controller.laws; model_free: the plan alternates ILC and EXCITATION '
              'trials; the mimo_ laws learn all joints at once)', choices=WIRED_LAWS),
    ParamSpec('model_file', '', "design model file (YAML or pickle) for the model-based "
              "laws (ilc_model.model_file; '' = from the Table-1 rigid plant and the default "
              "PD: norm_optimal linearised along every trial, the others LTI; several joints: "
              "a coupled model file, ilc_model.coupled_file; an experiment writes the run's "
              "own file instead)"),
    ParamSpec('current_limit_a', DEFAULT_CURRENT_LIMIT_A, 'project every Δu onto |Δu| <= '
              "limit [A], the drive limit as slider_sim's (0 = none)",
              0.0, 1e9),
    ParamSpec('norm_optimal_error_weight', NormOptimalSettings.error_weight,
              'norm_optimal: weight Q of ‖e_k+1‖² [1/m²]', 1e-300, 1e300),
    ParamSpec('norm_optimal_change_weight', NormOptimalSettings.change_weight,
              'norm_optimal: weight S of ‖Δu_k+1 − Δu_k‖² [1/A²]', 1e-300, 1e300),
    ParamSpec('norm_optimal_input_weight', NormOptimalSettings.input_weight,
              'norm_optimal: weight R of ‖Δu_k+1‖² [1/A²] (0 = none)', 0.0, 1e300),
    ParamSpec('norm_optimal_noise_min_gain', NormOptimalSettings.noise_min_gain,
              'norm_optimal: smallest gain of the noise shrinkage, the share of the '
              'measurement noise learned at the noise floor, in (0, 1] (1 = none)', 1e-300, 1.0),
    ParamSpec('norm_optimal_noise_band', NormOptimalSettings.noise_band,
              'norm_optimal: lower edge of the band where the trial-to-trial change of e is '
              'taken as noise, as a fraction of Nyquist, in (0, 1)', 1e-300, 1.0),
    ParamSpec('norm_optimal_noise_onset', NormOptimalSettings.noise_onset,
              'norm_optimal: the noise shrinkage acts once RMS(e) <= this × the estimated '
              'noise (>= 1; above, full steps)', 1.0, 1e300),
    ParamSpec('gradient_step_fraction', GradientSettings.step_fraction,
              'gradient: step β as a fraction of the monotonic bound 2/‖P‖², in (0, 1)',
              0.0, 1.0),
    ParamSpec('gradient_power_iterations', GradientSettings.power_iterations,
              'gradient: power iterations for ‖P‖', 1, 10000),
    ParamSpec('inverse_gain', InverseSettings.gain, 'inverse: learning gain γ in (0, 2)',
              0.0, 2.0),
    ParamSpec('inverse_zero_radius', InverseSettings.zero_radius,
              'inverse: model zeros with this <= |z| <= 1/this are inverted by ZPETC', 0.0, 1.0),
    ParamSpec('inverse_q_cutoff_hz', InverseSettings.q_cutoff_hz,
              'inverse: zero-phase Q-filter cut-off [Hz] (0 = none)', 0.0, 1e9),
    ParamSpec('inverse_q_order', InverseSettings.q_order,
              'inverse: Butterworth order of one Q pass', 1, 10),
    ParamSpec('inverse_nmp_method', InverseSettings.nmp_method,
              "inverse: model zeros with |z| > 1/zero_radius: 'stable_inversion' (exact, "
              "anti-causal) or 'zpetc' (zero phase, not exact)", choices=NMP_METHODS),
    ParamSpec('model_free_step_size', ModelFreeSettings.step_size,
              'model_free: step β of Δu_k+1 = Δu_k + β·Pᵀe_k [A²/m²], > 0', 1e-300, 1e300,
              per_joint=True),
    ParamSpec('model_free_excitation_a', ModelFreeSettings.excitation_a,
              'model_free: amplitude a of the time-reversed error in the excitation '
              'trial [A], > 0', 1e-300, 1e300, per_joint=True),
    ParamSpec('mimo_norm_optimal_error_weight', MimoNormOptimalSettings.error_weight,
              'mimo_norm_optimal: weight Q of ‖e_k+1‖² per joint [1/m²]', 1e-300, 1e300),
    ParamSpec('mimo_norm_optimal_change_weight', MimoNormOptimalSettings.change_weight,
              'mimo_norm_optimal: weight S of ‖Δu_k+1 − Δu_k‖² per joint [1/A²]',
              1e-300, 1e300),
    ParamSpec('mimo_norm_optimal_input_weight', MimoNormOptimalSettings.input_weight,
              'mimo_norm_optimal: weight R of ‖Δu_k+1‖² per joint [1/A²] (0 = none)',
              0.0, 1e300),
    ParamSpec('mimo_gradient_step_fraction', MimoGradientSettings.step_fraction,
              'mimo_gradient: step β as a fraction of the monotonic bound 2/‖P‖², in (0, 1)',
              0.0, 1.0),
    ParamSpec('mimo_gradient_power_iterations', MimoGradientSettings.power_iterations,
              'mimo_gradient: power iterations for ‖P‖', 1, 10000),
    ParamSpec('mimo_inverse_gain', MimoInverseSettings.gain,
              'mimo_inverse: learning gain γ in (0, 2)', 0.0, 2.0),
    ParamSpec('mimo_inverse_q_cutoff_hz', MimoInverseSettings.q_cutoff_hz,
              'mimo_inverse: zero-phase Q-filter cut-off [Hz] per joint (0 = none)', 0.0, 1e9),
    ParamSpec('mimo_inverse_q_order', MimoInverseSettings.q_order,
              'mimo_inverse: Butterworth order of one Q pass', 1, 10),
    ParamSpec('constrained_error_weight', ConstrainedSettings.error_weight,
              'constrained: weight Q of ‖e_k+1‖² [1/m²]', 1e-300, 1e300),
    ParamSpec('constrained_change_weight', ConstrainedSettings.change_weight,
              'constrained: weight S of ‖Δu_k+1 − Δu_k‖² [1/A²]', 1e-300, 1e300),
    ParamSpec('constrained_input_weight', ConstrainedSettings.input_weight,
              'constrained: weight R of ‖Δu_k+1‖² [1/A²] (0 = none)', 0.0, 1e300),
    ParamSpec('constrained_rate_limit_a_per_s', ConstrainedSettings.rate_limit_a_per_s,
              'constrained: bound on |dΔu/dt| of the next feed-forward [A/s] (0 = none); '
              'the current bound is current_limit_a', 0.0, 1e300),
    ParamSpec('constrained_error_tube_m', ConstrainedSettings.error_tube_m,
              'constrained: bound on the predicted |e_k+1| [m] (0 = none; an infeasible '
              'tube refuses the update)', 0.0, 1e300),
    ParamSpec('constrained_tolerance', ConstrainedSettings.tolerance,
              'constrained: OSQP absolute and relative tolerance (scaled QP; the solution '
              'is polished)', 1e-300, 1.0),
    ParamSpec('constrained_max_iterations', ConstrainedSettings.max_iterations,
              'constrained: OSQP iteration limit per update', 1, 100_000_000),
    ParamSpec('storage_dir', '', "directory of the trial store ('' = no storage)"),
    ParamSpec('resume', True, 'resume from the last trial in storage_dir'),
    ParamSpec('divergence_patience', _GUARD.patience,
              'stop learning (publish the best Δu so far) when '
              'max|e| grows in this many consecutive trials (0 = never)', 0, 1_000_000),
    ParamSpec('divergence_bound_m', _GUARD.bound_m, 'stop learning when max|e| exceeds this [m] '
              '(0 = divergence_bound_factor × max|e| of the first trial)', 0.0, 1e9),
    ParamSpec('divergence_bound_factor', _GUARD.bound_factor,
              'relative bound on max|e|, × max|e| of '
              'the first trial (0 = none; used when divergence_bound_m is 0)', 0.0, 1e9),
    ParamSpec('divergence_tolerance', _GUARD.tolerance, 'relative growth of max|e| that counts for '
              'divergence_patience: max|e_k| > (1 + tolerance)·max|e_k−1|', 0.0, 1e9),
    ParamSpec('divergence_unfreeze_after_trials', _GUARD.unfreeze_after_trials,
              'unfreeze learning after this many '
              'consecutive good trials at the best Δu (0 = only on a ~/unfreeze request)',
              0, 1_000_000),
    ParamSpec('divergence_unfreeze_margin', _GUARD.unfreeze_margin,
              'a good trial while frozen has max|e| <= '
              '(1 + margin)·best max|e| (and within the bound)', 0.0, 1e9),
    ParamSpec('divergence_max_unfreezes', _GUARD.max_unfreezes,
              'automatic unfreezes allowed in a run (then '
              'only a ~/unfreeze request unfreezes)', 0, 1_000_000),
    ParamSpec('max_command_miss_fraction', DEFAULT_MAX_MISS_FRACTION,
              'wall-clock plant: do not learn from a trial whose late + missing commands '
              'exceed this fraction of N (ilc_motion_common.command_timing)', 0.0, 1.0),
    KEY_PARAM_SPEC,
)
