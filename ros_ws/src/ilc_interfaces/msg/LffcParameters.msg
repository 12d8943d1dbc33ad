# Parameters of the MRAS learning feed-forward of each joint
#   u_ff = a_m * r'' + b_m * r' + c_m * tanh(1000 * r') + d_m   [A]
# (r, r', r'' = the joint's reference position, velocity, acceleration).

std_msgs/Header header
uint32 trial             # trial index k
uint32 sample            # sample index within the trial at which these values held
string[] joint_names     # joints, in the order of the arrays below
float64[] a_m            # inertia term per joint [A*s^2/m] (ideal m/km)
float64[] b_m            # viscous term per joint [A*s/m] (ideal d/km)
float64[] c_m            # Coulomb term per joint [A] (ideal dc/km)
float64[] d_m            # constant offset per joint [A] (learns a constant disturbance force / km)
