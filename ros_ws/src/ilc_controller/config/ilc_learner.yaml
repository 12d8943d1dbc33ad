# ilc_learner parameters (defaults; the node declares the same values in code).
/**:
  ros__parameters:
    enabled: true                # false = PD only (Δu = 0)
    learning_signal: feedback    # 'feedback' (u_fb, paper eq. 16) or 'error' (e)
    kp: 1.0                      # proportional learning gain
    kd_s: 0.0128                 # derivative learning gain [s] = m/(km Kd)
    lead_samples: 1              # phase lead [samples]
    q_cutoff_hz: 0.0             # Q-filter cut-off [Hz] (0 = none)
    q_order: 2                   # Butterworth order per pass
    law: pd_type                 # pd_type | norm_optimal | gradient | inverse
    model_file: ''               # design model YAML ('' = Table-1 rigid plant + default PD)
    current_limit_a: 10.0        # |Δu| <= limit [A] (0 = none; ilc_motion_common.limits)
    norm_optimal_error_weight: 10000000000.0   # Q [1/m²]
    norm_optimal_change_weight: 1.0            # S [1/A²]
    norm_optimal_input_weight: 0.0             # R [1/A²]
    gradient_step_fraction: 0.5  # β / (2/‖P‖²)
    gradient_power_iterations: 30
    inverse_gain: 0.5            # γ
    inverse_zero_radius: 0.9     # zeros outside: ZPETC
    inverse_q_cutoff_hz: 100.0   # Q-filter [Hz]
    inverse_q_order: 2
    storage_dir: ''              # trial store ('' = none); the orchestrator passes runs/<run>/learner
    resume: true                 # resume from the last stored trial
    # divergence guard: stop learning and publish the best Δu so far
    divergence_patience: 3       # max|e| grew in this many consecutive trials (0 = off)
    divergence_bound_m: 0.0      # absolute bound on max|e| [m] (0 = factor × trial-0 max|e|)
    divergence_bound_factor: 10.0  # relative bound (0 = none)
    divergence_tolerance: 0.0    # growth counts when max|e_k| > (1 + tol)·max|e_k-1|
    # way out of a frozen guard (also: the ~/unfreeze service, std_srvs/Trigger)
    divergence_unfreeze_after_trials: 3  # unfreeze after this many good trials at the best Δu (0 = only on request)
    divergence_unfreeze_margin: 0.5      # good: max|e| <= (1 + margin)·best max|e|, within the bound
    divergence_max_unfreezes: 3          # automatic unfreezes allowed in a run
    graph_key_file: ''           # graph key (set by the orchestrator; '' = none)
