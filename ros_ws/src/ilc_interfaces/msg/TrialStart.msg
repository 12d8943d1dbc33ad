# Start of trial k, from the experiment plan (orchestrator) to the plant and the controller.
# header.frame_id = "<k>:<tag>" with the graph key (tag over trial, seq, samples, phase),
# "<k>" without one.

std_msgs/Header header
uint32 trial      # trial index k, from 0
uint32 seq        # grows with every start of the run; a node refuses a seq it has seen
uint32 samples    # samples N of the trial (0 = unknown)
uint8 phase       # TrialData.PHASE_PD / PHASE_LFFC / PHASE_ILC: what the controller runs
