# Everything recorded in one trial, published once at its end.

# Phase of the trial (who makes the feed-forward).
uint8 PHASE_PD=0          # PD feedback alone
uint8 PHASE_LFFC=1        # PD + the MRAS learning feed-forward (LFFC)
uint8 PHASE_ILC=2         # PD + the ILC feed-forward du_k
uint8 PHASE_EXCITATION=3  # an identification / excitation trial

std_msgs/Header header    # stamp: end of the trial (simulated time in lockstep);
                          # frame_id "<k>:<tag>" with the graph key, "<k>" without
uint32 trial              # trial index k, from 0
uint8 phase               # one of PHASE_*: the phase trial/start asked for, echoed
float64 dt_s              # sample time [s]
uint32 samples            # samples per signal
string[] joint_names      # joints of the trial, in order
Signal[] signals          # r, y, e = r - y, u_fb ... each with its unit
LockstepHealth health     # exchange counters of this trial
