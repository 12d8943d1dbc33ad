# A move that needs more current than the drive gives (issue 27, item 3): the paper's
# rigid slider and PD, printer moves of 0.1 s (0 <-> 0.1 m; the PD trial commands 4.8 A,
# the learned move needs about 3.6 A) on a 4 s trial, and a 3 A drive: slider_sim clips
# the total current at 3 A, pd_controller refuses a feed-forward above it, and the
# constrained law keeps the predicted total u_ff + u_fb within it (its QP's constraint).
# Plan: trial 0 PD, trials 1..6 ILC (no LFFC trial).
#   scripts/run_experiment.py --config scripts/config/saturated_move.yaml
# (the clipped norm-optimal law for comparison: --law norm_optimal)
name: saturated_move
iterations: 6
shared:
  current_limit_a: 3.0
nodes:
  trajectory_server:
    duration_s: 4.0
    move_time_s: 0.1
  ilc_learner:
    law: constrained
