# The paper's experiment. The nodes' declared defaults (their ParamSpecs) are the
# paper's setup: rigid slider (Table 1) at 1 kHz, printer-like reference (quintic
# 0 <-> 0.1 m moves in 0.2 s, 0.5 s dwells, 10 s), 2 N step disturbance from t = 8 s,
# PD 10 Hz (Kp = 207.8 A/m, Kd = 4.1 A s/m), PD-type ILC learning from the feedback
# output (eq. 16) with H = 1 + 0.0128 s and a one-sample lead. This file sets only
# what differs from them (tests/unit/test_one_default.py fails if it repeats a
# default); `ros2 param describe` or the node modules' PARAMETERS list them all.
#
# Trial 0 is PD only, trial 1 LFFC + PD (MRAS learning feed-forward, section 3), and
# trials 2..31 (30 ILC iterations) apply the ILC feed-forward initialised from the
# LFFC's (section 5). `iterations` counts the trials after trial 0.
#
# Other keys (defaults in ilc_motion/experiment.py ExperimentConfig): tolerance_m,
# trial_timeout_s, ready_timeout_s, composed, ...; `shared:` sets a quantity several
# nodes declare once for all of them (dt_s, current_limit_a), `nodes: <node>:` one
# node's parameters.
name: paper
iterations: 31
lffc_trials: 1            # the plan: trial 0 PD, trial 1 LFFC + PD (paper section 5), then ILC
