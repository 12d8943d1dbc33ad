# pd_controller parameters (defaults; the node declares the same values in code).
/**:
  ros__parameters:
    kp_a_per_m: 207.8        # Kp [A/m]
    kd_as_per_m: 4.1         # Kd [A s/m]
    # MRAS-based learning feed-forward (paper section 3), run in the trials whose
    # trial/start has phase LFFC (the experiment plan decides: experiment lffc_trials);
    # the LFFC output replaces Δu_k there.
    lffc_gain_acceleration: 10.0          # γ_a [1/s]
    lffc_gain_velocity: 10.0              # γ_b [1/s]
    lffc_gain_coulomb: 10.0               # γ_c [1/s]
    lffc_gain_bias: 10.0                  # γ_d [1/s]
    lffc_acceleration_scale_mps2: 10.0    # regressor scale r̈_s [m/s²]
    lffc_velocity_scale_mps: 1.0          # regressor scale ṙ_s [m/s]
    lffc_coulomb_slope_s_per_m: 1000.0    # tanh(slope·ṙ) slope [s/m]
    lffc_publish_every: 100               # samples between lffc/parameters messages
    current_limit_a: 10.0                 # refuse a feed-forward above |i| [A] (0 = none)
    graph_key_file: ''                    # graph key (set by the orchestrator; '' = none)
