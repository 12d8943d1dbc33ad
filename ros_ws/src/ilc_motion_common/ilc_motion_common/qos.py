"""QoS profiles of the ilc-motion topics (see docs/GRAPH.md, "Topics")."""
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)

from . import topics

#: Per-sample lockstep traffic (state, command) and trial start: reliable, volatile.
#: The depth is the publisher's resend window: the lockstep pair never has more
#: than one sample in flight, but the recorder (another process, which can be
#: starved of CPU for 100+ ms on a loaded machine) must still get every sample,
#: so a reliable writer keeps 20,000 samples for it: two default trials, ~3 s at the
#: composed rate (2000, 0.3 s there, lost samples under load; docs/GRAPH.md, "Topics").
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20_000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)

#: The writers of the per-sample topics (slider_sim's state, pd_controller's
#: command) and the recorder's readers: as STREAM, but TRANSIENT_LOCAL, so a reader
#: that DDS re-matches mid-trial (after a pause longer than the 20 s participant lease,
#: a volatile reader gets nothing published before the match) receives the writer's
#: last STREAM.depth samples again and the bag loses none. The nodes' own readers stay
#: volatile (STREAM, compatible): the lockstep pair never sees old samples. Every
#: sample names its trial in ``header.frame_id`` (``"<k>"`` or ``"<k>:<tag>"``), so
#: the recorder keeps a re-sent sample of another trial out of this trial's bag.
#: A JointTrajectoryController's trajectory input (``<controller>/joint_trajectory``):
#: reliable, volatile, depth 10, as ros2_controllers subscribes it (jtc_sim, and
#: jtc_learner's writer). The JTC mode's ``joint_states`` use STREAM.
JTC_TRAJECTORY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)

SAMPLE_WRITER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM.depth,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The composed host's batches of its own stream samples for the recorder
#: (``recorder/samples``, ilc_interfaces/SampleBatch, one every few ms): reliable and
#: TRANSIENT_LOCAL like SAMPLE_WRITER, so a recorder that DDS re-matches mid-trial gets
#: the last batches again (the recorder keeps re-sent samples of another trial out, as
#: for SAMPLE_WRITER). 1000 batches hold at least SAMPLE_WRITER's 20,000 samples once
#: a batch carries 20 or more (the composed host sends ~100 a batch, at most
#: ilc_composition.record_tap.MAX_BATCH_SAMPLES: ~12 MB of history at most).
SAMPLE_BATCH = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Once-per-trial data (reference, trial data, feed-forward): reliable and latched,
#: so a late joiner (a restarted node, the recorder) still gets the last message.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The readers of the latched topics: as LATCHED, but their history keeps every sample
#: until it is taken (KEEP_ALL; reliable, so a writer waits for a full reader instead
#: of its samples being dropped). At a match every TRANSIENT_LOCAL writer of the topic
#: delivers its last sample at once; a depth-1 reader keeps only the one that came
#: last, so a foreign writer's latched message (which the graph-key check then
#: refuses) replaced the real one in about half the matches (measured: 9-13 of 20
#: matches lost the real reference; 0 of 20 with depth 10); and a foreign writer's
#: flood (1,000 messages/s) pushed the real trial data out of a depth-10 reader
#: before it was taken. Writers keep depth 1: a late joiner needs only the last.
LATCHED_READER = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=10,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``lffc/parameters`` (pd_controller, LFFC trials only): reliable, latched, depth 1.
#: Kept out of BY_TOPIC until the recorder's DEFAULT_TOPICS records it
#: (ros_ws/src/ilc_motion/test/integration/test_recorder.py publishes on every BY_TOPIC
#: entry and waits for the recorder to match each one).
LFFC_PARAMETERS = LATCHED

#: QoS of every topic's writers, by name, for the recorder and the tests (a reader of a
#: latched topic uses LATCHED_READER).
BY_TOPIC = {
    topics.TRIAL_START: STREAM,
    topics.REFERENCE: LATCHED,
    topics.SLIDER_STATE: SAMPLE_WRITER,
    topics.SLIDER_COMMAND: SAMPLE_WRITER,
    topics.TRIAL_DATA: LATCHED,
    topics.FEEDFORWARD: LATCHED,
}
