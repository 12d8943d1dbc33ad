# Health of the lockstep exchange of one trial (plant state n <-> controller command n).

bool valid           # true when every sample was exchanged exactly once, in order
uint32 lost          # samples with no command
uint32 duplicates    # samples answered more than once
uint32 stale         # messages for an earlier sample or trial, ignored
uint32 bad           # malformed messages (wrong length, non-finite), refused

# Wall-clock command timing (for wall-clock runs; lockstep runs leave it unmeasured).
uint32 commands_on_time   # commands that arrived before the next sample was due
uint32 commands_late      # commands that arrived after the next sample was due
uint32 commands_missing   # samples with no command at all
float64 latency_p50_s     # state-to-command latency, median [s]; NaN = not measured
float64 latency_p99_s     # 99th percentile [s]; NaN = not measured
float64 latency_max_s     # maximum [s]; NaN = not measured
