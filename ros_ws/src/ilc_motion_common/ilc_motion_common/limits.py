"""Actuator limits shared by the plant, the controller and the learner.

One home for the motor current limit's default: ``slider_sim`` saturates the
current it integrates at ``current_limit_a``, and ``pd_controller`` refuses a
feed-forward whose magnitude exceeds it (a feed-forward the drive cannot apply is
a fault, not something to clip silently).
"""

#: Default motor current limit |i| <= 10 A. A real drive always has one. The
#: default experiment peaks at 1.6 A (PD only, 14.4 m/s² on 0.3 kg plus friction and
#: the 2 N step), so 10 A (57 N with km = 5.7 N/A, 190 m/s² on the bare slider) never
#: saturates the paper's experiment while it bounds what a wrong input can do; a
#: small servo drive of this size is typically rated 3-5 A continuous, 10 A peak.
DEFAULT_CURRENT_LIMIT_A = 10.0
