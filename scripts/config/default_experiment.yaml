# The paper's experiment: rigid slider (Table 1) at 1 kHz, printer-like reference
# (quintic 0 <-> 0.1 m moves in 0.2 s, 0.5 s dwells, 10 s), 2 N step disturbance
# from t = 8 s, PD 10 Hz (Kp = 207.8 A/m, Kd = 4.1 A s/m), PD-type ILC learning
# from the feedback output (eq. 16) with H = 1 + 0.0128 s and a one-sample lead.
# Trial 0 is PD only, trial 1 LFFC + PD (MRAS learning feed-forward, section 3), and
# trials 2..31 (30 ILC iterations) apply the ILC feed-forward initialised from the
# LFFC's (section 5). `iterations` counts the trials after trial 0.
name: paper
iterations: 31
lffc_trials: 1            # the plan: trial 0 PD, trial 1 LFFC + PD (paper section 5), then ILC
tolerance_m: 0.0          # stop when max|e| <= tolerance [m] (0 = run every iteration)
trial_timeout_s: 60.0     # deadline for one trial [s]
ready_timeout_s: 60.0     # deadline for the graph to come up [s]
composed: false           # true: slider_sim + pd_controller in one process (--composed)
nodes:                    # per-node parameter overrides (on top of config/<node>.yaml)
  trajectory_server:
    profile: printer
    dt_s: 0.001
    duration_s: 10.0
    stroke_m: 0.1
    move_time_s: 0.2
    dwell_s: 0.5
  slider_sim:
    model: rigid
    dt_s: 0.001
    disturbance_force_n: 2.0
    disturbance_start_s: 8.0
    noise_std_m: 0.0
  pd_controller:
    kp_a_per_m: 207.8
    kd_as_per_m: 4.1
  ilc_learner:
    learning_signal: feedback
    kp: 1.0
    kd_s: 0.0128
    lead_samples: 1
    q_cutoff_hz: 0.0
