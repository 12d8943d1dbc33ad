# The XY gantry of gantry_xy.yaml with the frame 4° out of square (docs/LAWS_MIMO_CONSTRAINED.md,
# Table 1): 7 % of each motor's force acts along the other axis. The MIMO laws learn both
# joints at once on their coupled model, which the experiment writes into the run folder
# from these slider_sim and pd_controller parameters (design_model.yaml, ilc_model.coupled_file):
#   scripts/run_experiment.py --config scripts/config/gantry_coupled.yaml
#   scripts/run_experiment.py --config scripts/config/gantry_coupled.yaml --law norm_optimal
#     (the decoupled comparison: each joint on its own model, the coupling unmodelled)
#   --set slider_sim.force_coupling=[0.0,0.05,0.05,0.0]   another coupling
# No Coulomb friction (Table 1's first case): the coupling, which the MIMO law models and
# the decoupled laws do not, is then the only difference between them; with friction
# (--set slider_sim.coulomb_friction_n=0.5 --set slider_sim.gantry_x.coulomb_friction_n=1.0)
# the LTI models' missing friction dominates instead (the docs' second table).
# Plan: trial 0 PD, trials 1..5 ILC (no LFFC trial).
name: gantry_coupled
iterations: 5
shared:
  joint_names: [gantry_x, gantry_y]
nodes:
  slider_sim:
    force_coupling: [0.0, 0.07, 0.07, 0.0]
    coulomb_friction_n: 0.0
    gantry_x: {mass_kg: 0.9, viscous_friction_ns_per_m: 6.0}
  trajectory_server:
    gantry_y: {stroke_m: 0.05, start_delay_s: 0.25}
  pd_controller:
    gantry_x: {kp_a_per_m: 623.3, kd_as_per_m: 12.84}
  ilc_learner:
    law: mimo_norm_optimal
    gantry_x: {kd_s: 0.0123}
