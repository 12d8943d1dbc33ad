# State of jtc_learner (ILC through a JointTrajectoryController), latched; published at
# start and whenever a trial is sent, learned from or refused.

# Run state (state). Not Feedforward's learning_state: jtc_learner has no freeze or
# disable, it runs its trials and ends done or failed.
uint8 WAITING=0  # no usable reference yet
uint8 RUNNING=1  # trials are sent and learned from
uint8 DONE=2     # trial `iterations` learned from: finished
uint8 FAILED=3   # given up: max_refusals trials refused in a row, or the reference cannot be learned from

# What happened last (event); event_trial is the trial it is about.
uint8 EVENT_STARTED=0       # the node started
uint8 EVENT_SENT=1          # event_trial sent on <controller_name>/joint_trajectory
uint8 EVENT_LEARNED=2       # event_trial learned from (and stored with storage_dir)
uint8 EVENT_REFUSED=3       # event_trial refused, nothing learned or stored; reason says why
uint8 EVENT_BAD_SETTINGS=4  # the reference cannot be learned from with these settings; reason says why

std_msgs/Header header        # stamp: node clock at publication
uint8 state                   # WAITING / RUNNING / DONE / FAILED
uint8 event                   # EVENT_*
uint32 event_trial            # trial the event is about (0 for EVENT_STARTED / EVENT_BAD_SETTINGS)
uint32 next_trial             # trial running or sent next (k); after DONE the last one, `iterations`
uint32 iterations             # ILC iterations after the PD-only trial 0 (trials 0..iterations)
uint32 refusals               # trials refused in a row (0 after a trial learned from)
string reason                 # why event_trial was refused / the settings rejected ('' otherwise)

string[] joint_names          # the joints learned, in order (the reference's; [] before it)

# The last trial learned from (last_trial = -1: none yet, the fields below are 0 / NaN).
int32 last_trial              # last trial learned from; -1 = none yet
float64 last_max_abs_error_m  # its max|e| [m], e = r - y, the largest over the joints; NaN = none yet
float64[] last_max_abs_error_per_joint_m  # its max|e| [m] per joint, in joint_names order; NaN = none yet
# Its joint_states as resampled onto the reference grid (ilc_controller.resample's ResampleReport).
uint32 samples                # joint_states messages in the trial window
uint32 duplicates             # dropped for a repeated stamp
uint32 late_spacings          # stamp spacings > 1.5 dt (a missed sample or more)
float64 spacing_mean_s        # stamp spacing mean [s]
float64 spacing_std_s         # stamp spacing standard deviation (jitter) [s]
float64 spacing_p99_s         # stamp spacing 99th percentile [s]
float64 spacing_max_s         # longest stamp spacing inside the grid's span [s]
float64 missing_head_s        # grid time before the first sample [s] (0 = covered)
float64 missing_tail_s        # grid time after the last sample [s] (0 = covered)
