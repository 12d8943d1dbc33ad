"""The sample time the reference and the plant share.

One home for its default: ``trajectory_server`` samples the reference at ``dt_s`` and
``slider_sim`` integrates one sample per command at ``dt_s``; both declare the
parameter with this default, and an experiment sets it once for both (``shared:`` of
the experiment file).
"""

#: Default sample time dt = 1 ms (1 kHz, the paper's).
DEFAULT_DT_S = 0.001
