# Command timing of one wall-clock trial (slider_sim clock_mode wall_clock), published
# latched on slider/command_timing: once at trial/start (complete false: "trial k runs
# in wall-clock time, its timing follows") and once when its timing closed
# (complete true). Counting rules: ilc_motion_common.command_timing.
# Field names as LockstepHealth's timing fields.

std_msgs/Header header    # stamp: sim time of the trial's end (N·dt; 0 at the start);
                          # frame_id "<k>:<tag>" (graph key tag; "<k>" without a key)
uint32 trial              # trial index k
bool complete             # false: announcement at trial start; true: the final counts
float64 dt_s              # sample time [s]
uint32 samples            # N = commands_on_time + commands_late + commands_missing
uint32 commands_on_time   # arrived before the next sample was due
uint32 commands_late      # arrived after the next sample was due (not applied retroactively)
uint32 commands_missing   # never arrived before the timing closed
uint32 commands_duplicate # a second command for a sample already answered (ignored)
float64 latency_p50_s     # state-to-command latency, median [s]; NaN = none arrived
float64 latency_p99_s     # 99th percentile [s]
float64 latency_max_s     # maximum [s]
float64 wake_late_max_s   # the plant loop's own worst lateness against its deadlines [s]
