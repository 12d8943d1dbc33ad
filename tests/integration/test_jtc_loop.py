"""JTC mode on live topics: trajectory_server, jtc_sim (the JTC stand-in, wall
clock) and jtc_learner in the test's own ROS domain; the learner learns from
/joint_states alone. Short trials (2 s reference), 3 ILC iterations; every wait
is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from ilc_interfaces.msg import JtcLearnerStatus  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ilc_controller.trial_store import TrialStore  # noqa: E402
from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion_common import jtc_topics, qos  # noqa: E402

from test_nodes import STARTUP_S, TRAJ, spec  # noqa: E402

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')

JTC_SIM = ('slider_sim', 'jtc_sim')
JTC_LEARNER = ('ilc_controller', 'jtc_learner')
READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Statuses:
    def __init__(self, node) -> None:
        self.lock = threading.Lock()
        self.msgs: list[JtcLearnerStatus] = []
        node.create_subscription(JtcLearnerStatus, jtc_topics.JTC_LEARNER_STATUS, self._on,
                                 READER)

    def _on(self, msg: JtcLearnerStatus) -> None:
        with self.lock:
            self.msgs.append(msg)

    def last(self) -> JtcLearnerStatus | None:
        with self.lock:
            return self.msgs[-1] if self.msgs else None

    def state(self) -> int | None:
        last = self.last()
        return None if last is None else last.state


def test_jtc_learning_loop_reduces_the_error(launch_node, ros_node, tmp_path: Path) -> None:
    statuses = Statuses(ros_node)
    store_dir = tmp_path / 'store'
    launch_node(spec(TRAJ, duration_s=2.0))
    # The update loop on SCHED_FIFO 50, as controller_manager runs it: on normal
    # scheduling a loaded 2-core machine stalls a 1 kHz Python loop for tens of ms,
    # and a stall is a non-repeating disturbance no learning removes.
    sim = launch_node(spec(JTC_SIM, disturbance_start_s=1.0, thread_priority=50))
    learner = launch_node(spec(JTC_LEARNER, iterations=3, storage_dir=str(store_dir),
                               settle_s=0.5, max_refusals=5))
    deadline = STARTUP_S + 8 * 6.0 + 60.0   # 4 trials (+ refusals) of ~4 s, generous
    wait_until(lambda: statuses.state() in (JtcLearnerStatus.DONE, JtcLearnerStatus.FAILED),
               deadline, poll_s=0.05, what='jtc_learner state done')
    last = statuses.last()
    assert last.state == JtcLearnerStatus.DONE, statuses.msgs[-3:]
    assert (last.event, last.event_trial, last.next_trial, last.iterations, last.last_trial) \
        == (JtcLearnerStatus.EVENT_LEARNED, 3, 3, 3, 3), last
    assert sim.is_running() and learner.is_running()
    store = TrialStore(store_dir)
    assert store.indices() == [0, 1, 2, 3]
    errors = [store.load(k)['e'] for k in range(4)]
    peaks = [float(np.max(np.abs(e))) for e in errors]
    # The status carries the last trial's figures: its max|e| and how its joint_states
    # looked. How many samples arrive depends on the machine's load (a timing figure, not
    # asserted); the report must describe the 2 s window it covered.
    assert last.last_max_abs_error_m == peaks[3], (last.last_max_abs_error_m, peaks)
    assert last.samples > 0 and last.reason == '', last
    assert 0.0 < last.spacing_mean_s <= last.spacing_max_s, last
    assert last.spacing_p99_s <= last.spacing_max_s, last
    assert 1.5 < (last.samples - 1) * last.spacing_mean_s < 2.5, last
    rms = [float(np.sqrt(np.mean(e * e))) for e in errors]
    # PD alone on the 2 s reference with the 2 N step at 1 s: a few mm.
    assert 1e-3 < peaks[0] < 1e-2, peaks
    # Every iteration lowers the RMS error; the peak (which a stall of the loaded
    # machine in one trial can raise) ends well below PD alone.
    assert rms[1] < rms[0] and rms[2] < rms[1] and rms[3] < rms[2], rms
    assert peaks[3] < 0.2 * peaks[0], peaks
    # The stored feed-forward is what the next trial carried (N, one value per sample).
    assert store.load(0)['u_ff'].tolist() == [[0.0] * 2000]   # (n_joints, N)
    np.testing.assert_array_equal(store.load(1)['u_ff'], store.load(0)['next_delta_u'])


def test_jtc_learner_refuses_joint_states_with_other_names(launch_node, ros_node,
                                                           tmp_path: Path) -> None:
    """A driver publishing another joint's states: the trial is refused with the
    names in the reason, nothing is stored, the learner stays alive and sends the
    trial again.
    """
    statuses = Statuses(ros_node)
    store_dir = tmp_path / 'store'
    trajectories: list[JointTrajectory] = []
    js_pub = ros_node.create_publisher(JointState, jtc_topics.JOINT_STATES, qos.STREAM)
    ros_node.create_subscription(JointTrajectory,
                                 jtc_topics.trajectory_topic(), trajectories.append, 10)
    launch_node(spec(TRAJ, duration_s=0.5))
    learner = launch_node(spec(JTC_LEARNER, iterations=1, storage_dir=str(store_dir),
                               start_delay_s=0.3, settle_s=0.1, wait_s=5.0, max_refusals=5))
    wait_until(lambda: js_pub.get_subscription_count() >= 1 and trajectories,
               STARTUP_S + 10.0, what='the learner subscribed and trial 0 sent')

    def refused_for_names() -> bool:
        with statuses.lock:
            return any(m.event == JtcLearnerStatus.EVENT_REFUSED and m.event_trial == 0
                       and "['elbow']" in m.reason and "['slider']" in m.reason
                       for m in statuses.msgs)

    answered = 0
    deadline = time.monotonic() + 60.0
    while not refused_for_names():     # answer each trial sent with wrongly named states
        assert time.monotonic() < deadline, statuses.msgs[-3:]
        if len(trajectories) > answered:
            traj = trajectories[answered]
            answered += 1
            start = traj.header.stamp.sec * 1_000_000_000 + traj.header.stamp.nanosec
            for n in range(-5, 560):   # every sample of the window
                t = start + n * 1_000_000
                msg = JointState(name=['elbow'], position=[0.0], velocity=[0.0])
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
                js_pub.publish(msg)
        time.sleep(0.05)
    count = len(trajectories)
    wait_until(lambda: len(trajectories) > count or len(trajectories) >= 2, 10.0,
               what='trial 0 sent again')
    assert learner.is_running()
    assert TrialStore(store_dir).indices() == []
    refused = next(m for m in statuses.msgs if m.event == JtcLearnerStatus.EVENT_REFUSED)
    assert refused.state == JtcLearnerStatus.RUNNING and refused.refusals >= 1, refused
    assert refused.last_trial == -1 and math.isnan(refused.last_max_abs_error_m), refused
