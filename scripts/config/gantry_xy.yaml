# A two-axis printer gantry (issue 9, section 2): X carries the whole Y axis, Y is the
# print head. Scaled from Table 1 (the paper's slider = the Y carriage):
#   Y (gantry_y): the Table-1 slider, m = 0.3 kg, d = 3 N·s/m, dc = 0.5 N (the defaults);
#   X (gantry_x): 0.9 kg (head 0.3 kg + Y beam, belt and motor 0.6 kg), two rails:
#     d = 6 N·s/m, dc = 1.0 N; the same motor (km = 5.7 N/A).
# Each axis has its own 10 Hz PD loop (ζ = 0.7): Kp = m·ω²/km, Kd = (2ζ·m·ω − d)/km,
# which for Y is the paper's 207.8 A/m, 4.10 A·s/m and for X 623.3 A/m, 12.84 A·s/m;
# and its own PD-type learning gain kd = m/(km·Kd): 0.0128 s (Y), 0.0123 s (X).
# Coupling: the axes are 1.15° out of square (sin θ = 0.02), so 2 % of each motor's
# force acts along the other axis (slider_sim force_coupling, row-major 2×2); the
# laws are decoupled, the coupling repeats from trial to trial and ILC learns it.
# Reference: X runs the paper's printer profile (0 <-> 0.1 m, 0.2 s moves, 0.5 s
# dwells); Y moves 0 <-> 0.05 m with the same timing, 0.25 s later (its moves overlap
# the second half of X's), on the common 10 s, 1 kHz grid.
# Plan: trial 0 PD, trial 1 LFFC + PD, trials 2..21 ILC (20 iterations).
#   scripts/run_experiment.py --config scripts/config/gantry_xy.yaml
name: gantry_xy
iterations: 21
lffc_trials: 1
shared:
  joint_names: [gantry_x, gantry_y]
nodes:
  slider_sim:
    force_coupling: [0.0, 0.02, 0.02, 0.0]
    gantry_x: {mass_kg: 0.9, viscous_friction_ns_per_m: 6.0, coulomb_friction_n: 1.0}
  trajectory_server:
    gantry_y: {stroke_m: 0.05, start_delay_s: 0.25}
  pd_controller:
    gantry_x: {kp_a_per_m: 623.3, kd_as_per_m: 12.84}
  ilc_learner:
    gantry_x: {kd_s: 0.0123}
