# slider_sim parameters (defaults; the node declares the same values in code).
# Pass with: --ros-args --params-file <share>/slider_sim/config/slider_sim.yaml
/**:
  ros__parameters:
    model: rigid                       # 'rigid' (paper eq. 4) or 'flexible' (Table 1)
    dt_s: 0.001                        # sample time [s]
    substeps: 10                       # ZOH substeps per sample
    # rigid slider (Table 1)
    mass_kg: 0.3                       # m [kg]
    motor_constant_n_per_a: 5.7        # km [N/A]
    viscous_friction_ns_per_m: 3.0     # d [N s/m]
    coulomb_friction_n: 0.5            # dc [N]
    coulomb_slope_s_per_m: 1000.0      # tanh(1000 v) of eq. 1 [s/m]
    # belt and frame flexibility (Table 1), used by model: flexible
    motor_mass_kg: 1.0e-05             # [kg]
    belt_stiffness_n_per_m: 80000.0    # [N/m]
    belt_damping_ns_per_m: 1.0         # [N s/m]
    frame_mass_kg: 0.8                 # [kg]
    frame_stiffness_n_per_m: 6000.0    # [N/m]
    frame_damping_ns_per_m: 6.0        # [N s/m]
    # repeating disturbance: step force on the slider from disturbance_start_s
    disturbance_force_n: 2.0           # [N] (0 = none)
    disturbance_start_s: 8.0           # [s]
    # non-repeating disturbances, new in every trial k, seeded with (disturbance_seed, k)
    disturbance_force_spread_n: 0.0    # step size force_n + U(-spread, spread) [N] (0 = fixed)
    disturbance_start_spread_s: 0.0    # step start start_s + U(-spread, spread) [s] (0 = fixed)
    disturbance_noise_std_n: 0.0       # band-limited random force, std [N] (0 = none)
    disturbance_noise_bandwidth_hz: 10.0  # its Butterworth -3 dB cutoff [Hz] (< 0.5/dt_s)
    disturbance_noise_order: 2         # its Butterworth order
    disturbance_seed: 0
    noise_std_m: 0.0                   # position noise std [m]
    noise_seed: 0
    current_limit_a: 10.0              # |i| limit [A] (0 = none; ilc_motion_common.limits)
    initial_position_m: 0.0            # [m]
    first_state_resend_s: 0.2          # resend state 0 after [s]
    max_first_state_resends: 100
    stall_resend_s: 0.5                # resend a stalled state n > 0 after [s]
    publish_clock: true
    graph_key_file: ''                 # graph key (set by the orchestrator; '' = none)
