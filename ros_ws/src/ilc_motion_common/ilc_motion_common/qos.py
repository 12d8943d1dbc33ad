"""QoS profiles of the ilc-motion topics (see README, "Topics")."""
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

from . import topics

#: Per-sample lockstep traffic (state, command) and trial start: reliable, volatile.
#: The depth is the publisher's resend window: the lockstep pair never has more
#: than one sample in flight, but the recorder (another process, which can be
#: starved of CPU for 100+ ms on a loaded machine) must still get every sample,
#: so a reliable writer keeps 20,000 samples for it: two default trials, ~3 s at the
#: composed rate (2000, 0.3 s there, lost samples under load; README, "Topics").
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20_000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

#: Once-per-trial data (reference, trial data, feed-forward): reliable and latched,
#: so a late joiner (a restarted node, the recorder) still gets the last message.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``lffc/parameters`` (pd_controller, LFFC trials only): reliable, latched, depth 1.
#: Kept out of BY_TOPIC until the recorder's DEFAULT_TOPICS records it
#: (tests/integration/test_recorder.py publishes on every BY_TOPIC entry and waits for
#: the recorder to match each one).
LFFC_PARAMETERS = LATCHED

#: QoS of every topic, by name, for the recorder and the tests.
BY_TOPIC = {
    topics.TRIAL_START: STREAM,
    topics.REFERENCE: LATCHED,
    topics.SLIDER_STATE: STREAM,
    topics.SLIDER_COMMAND: STREAM,
    topics.TRIAL_DATA: LATCHED,
    topics.FEEDFORWARD: LATCHED,
}
