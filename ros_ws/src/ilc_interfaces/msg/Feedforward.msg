# The feed-forward current du for one trial, from the learner to the controller.

# Learning state (LearnerStatus.learning_state uses the same values).
uint8 LEARNING=0   # du is updated after every trial
uint8 FROZEN=1     # learning stopped (e.g. by the divergence guard); du is the best trial's
uint8 DISABLED=2   # learning switched off; du is zero or fixed

std_msgs/Header header  # frame_id "<k>:<tag>" with the graph key, "<k>" without
uint32 trial            # the trial this du is for (k + 1 after trial k)
string[] joint_names    # joints, in the order of values
string unit             # unit of values: 'A' (motor current) here
uint32 samples          # samples per joint
float64[] values        # samples x joints, joint-major: all samples of joint 0, then joint 1 ...
uint8 learning_state    # one of LEARNING, FROZEN, DISABLED
int32 best_trial        # trial whose du gave the smallest max|e|; -1 = none yet
string law              # learning law, e.g. "pd_type"
