# trajectory_server parameters (defaults; the node declares the same values in code).
/**:
  ros__parameters:
    profile: printer         # 'printer', 'sinusoid' or 'csv'
    dt_s: 0.001              # sample time [s] (equal to the plant's)
    duration_s: 10.0         # [s]
    # printer: quintic moves start_m <-> start_m + stroke_m with dwells
    stroke_m: 0.1            # [m]
    move_time_s: 0.2         # [s]
    dwell_s: 0.5             # [s]
    start_m: 0.0             # [m]
    # sinusoid: offset + amplitude sin(2 pi f t)
    amplitude_m: 0.05        # [m]
    frequency_hz: 1.0        # [Hz]
    offset_m: 0.0            # [m]
    fade_in_s: 0.5           # fade-in from rest over the first 0.5 s [s] (0 = none)
    # csv: columns t,position[,velocity[,acceleration]] with a header row
    csv_path: ''
    graph_key_file: ''       # graph key (set by the orchestrator; '' = none)
