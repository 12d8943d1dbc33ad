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
    storage_dir: ''              # trial store ('' = none); the orchestrator passes runs/<run>/learner
    resume: true                 # resume from the last stored trial
