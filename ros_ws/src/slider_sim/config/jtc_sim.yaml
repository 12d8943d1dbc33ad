# jtc_sim parameters (defaults; the node declares the same values in code).
# Physics: slider_sim's parameters of the same names (see slider_sim.yaml).
/**:
  ros__parameters:
    model: rigid    # plant model: 'rigid' (paper eq. 4) or 'flexible' (motor, belt, slider and frame, Table 1)
    dt_s: 0.001    # sample time dt [s]
    substeps: 10    # integration substeps per sample (ZOH, Coulomb held)
    mass_kg: 0.3    # slider mass m [kg]
    motor_constant_n_per_a: 5.7    # motor constant km [N/A]
    viscous_friction_ns_per_m: 3.0    # viscous friction d [N·s/m]
    coulomb_friction_n: 0.5    # Coulomb friction level dc [N]
    coulomb_slope_s_per_m: 1000.0    # slope of dc·tanh(slope·v) [s/m]
    motor_mass_kg: 1.0e-05    # flexible model: motor inertia as a mass [kg]
    belt_stiffness_n_per_m: 80000.0    # flexible model: belt stiffness [N/m]
    belt_damping_ns_per_m: 1.0    # flexible model: belt damping [N·s/m]
    frame_mass_kg: 0.8    # flexible model: frame mass [kg]
    frame_stiffness_n_per_m: 6000.0    # flexible model: frame-to-ground stiffness [N/m]
    frame_damping_ns_per_m: 6.0    # flexible model: frame-to-ground damping [N·s/m]
    disturbance_force_n: 2.0    # repeating step force on the slider [N] (0 = none)
    disturbance_start_s: 8.0    # trial time the step force starts [s]
    noise_std_m: 0.0    # position measurement noise, standard deviation [m]
    noise_seed: 0    # noise RNG seed; trial k uses (noise_seed, k)
    current_limit_a: 10.0    # motor current saturation |i| <= limit [A] (0 = none; a real drive always has one)
    initial_position_m: 0.0    # slider position at rest at each trial start [m]
    controller_name: joint_trajectory_controller    # controller name: the trajectory topic is <controller_name>/joint_trajectory
    joint: slider    # name of the (prismatic) joint
    gains_p: 1184.46    # JTC gains.<joint>.p [N/m]
    gains_d: 23.37    # JTC gains.<joint>.d [N·s/m]
    ff_velocity_scale: 0.0    # JTC gains.<joint>.ff_velocity_scale [N·s/m]
    interpolation_method: splines    # JTC interpolation_method
    allow_nonzero_velocity_at_trajectory_end: false    # JTC parameter of that name
    thread_priority: 0    # SCHED_FIFO priority of the update thread, as controller_manager's thread_priority (0 = normal scheduling; needs CAP_SYS_NICE, else a warning and normal scheduling)
