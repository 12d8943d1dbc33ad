# State of the ILC learner, published after every trial it has learned from.

std_msgs/Header header
uint8 learning_state          # Feedforward.LEARNING / FROZEN / DISABLED (same values: 0 / 1 / 2)
uint32 next_trial             # trial the learner prepares du for
int32 best_trial              # trial with the smallest max|e|; -1 = none yet
float64 best_max_abs_error_m  # max|e| of best_trial [m], e = r - y (largest over the joints)
float64 last_max_abs_error_m  # max|e| of the last trial learned from [m] (largest over the joints)
int32 frozen_at_trial         # trial at which learning froze; -1 = not frozen
string law                    # learning law, e.g. "pd_type"
uint32 current_limit_active_samples  # samples of the last du clipped to the current limit (0 = none; all joints)
string event                  # what happened last, e.g. "learned_trial_3", "diverged_at_trial_7"
string[] joint_names          # joints, in the order of the arrays below
float64[] best_max_abs_error_per_joint_m  # max|e| of best_trial per joint [m] (NaN = none yet)
float64[] last_max_abs_error_per_joint_m  # max|e| of the last trial learned from, per joint [m] (NaN = none)
