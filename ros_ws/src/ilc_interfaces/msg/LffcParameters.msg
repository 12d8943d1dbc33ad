# Parameters of the MRAS learning feed-forward
#   u_ff = a_m * r'' + b_m * r' + c_m * tanh(1000 * r') + d_m   [A]
# (r, r', r'' = reference position, velocity, acceleration).

std_msgs/Header header
uint32 trial     # trial index k
uint32 sample    # sample index within the trial at which these values held
float64 a_m      # inertia term [A*s^2/m] (ideal m/km)
float64 b_m      # viscous term [A*s/m] (ideal d/km)
float64 c_m      # Coulomb term [A] (ideal dc/km)
float64 d_m      # constant offset [A] (learns a constant disturbance force / km)
