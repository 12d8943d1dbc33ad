# pd_controller parameters (defaults; the node declares the same values in code).
/**:
  ros__parameters:
    kp_a_per_m: 207.8        # Kp [A/m]
    kd_as_per_m: 4.1         # Kd [A s/m]
