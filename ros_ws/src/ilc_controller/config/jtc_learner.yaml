# jtc_learner parameters (defaults; the node declares the same values in code).
/**:
  ros__parameters:
    controller_name: joint_trajectory_controller    # the JTC: trials go to <controller_name>/joint_trajectory
    iterations: 5    # ILC iterations after the PD-only trial 0
    learning_signal: feedback    # 'feedback': s = p·e + d·ė, the JTC's PD output rebuilt with jtc_p, jtc_d (paper eq. 16); 'error': s = e
    kp: 1.0    # proportional learning gain (1 for feedback; N/m for error)
    kd_s: 0.0128    # derivative learning gain [s] for feedback (N·s/m for error); paper: m/(km·Kd)
    lead_samples: 1    # phase lead λ of the learning operator [samples]
    q_cutoff_hz: 0.0    # zero-phase Butterworth Q-filter cut-off [Hz] (0 = none)
    q_order: 2    # Butterworth order of one Q-filter pass
    jtc_p: 1184.46    # the JTC's gains.<joint>.p [N/m] (to rebuild its PD output)
    jtc_d: 23.37    # the JTC's gains.<joint>.d [N·s/m]
    start_delay_s: 2.0    # a trial starts this long after it is sent [s]
    release_s: 0.2    # the release point (effort ramps to 0) comes this long after the reference's last point [s] (0 = none)
    settle_s: 1.0    # the next trial starts at least this long after the release point [s]
    margin_s: 0.05    # record /joint_states this long past the reference's end [s]
    wait_s: 10.0    # learn from what arrived this long past the recording window at the latest (normally a joint_states stamped past it ends the recording) [s]
    max_gap_s: 0.02    # longest allowed gap in the samples and missing head or tail [s]
    resample_method: linear    # position interpolation onto the reference grid: 'linear' or 'hermite'
    max_refusals: 3    # trials refused in a row before giving up
    storage_dir: ''    # directory of the trial store ('' = no storage)
