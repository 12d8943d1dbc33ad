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


def moving_rms(trial: dict) -> np.ndarray:
    """RMS error [m] of each joint from the reference's first move on ((n_joints,)).

    The plant runs on between trials (no reset), so a trial starts wherever the
    JTC's PD left the slider after the previous one: within its Coulomb band,
    up to F_c/p = 0.5 N / 1184 N/m = 0.42 mm off r(0), a different offset each
    trial (it depends on how the 2 N step's end and the release ramp met the
    friction). No feed-forward learns that, and over the 0.5 s dwell at the start
    of a 2 s reference it alone is an RMS of up to 0.2 mm; the learning is judged
    from the first move on.
    """
    r, e = np.atleast_2d(trial['r']), np.atleast_2d(trial['e'])
    out = []
    for rj, ej in zip(r, e):
        first = int(np.argmax(rj != rj[0]))
        out.append(float(np.sqrt(np.mean(ej[first:] ** 2))))
    return np.array(out)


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
    rms = [float(moving_rms(store.load(k))[0]) for k in range(4)]
    # PD alone on the 2 s reference with the 2 N step at 1 s: a few mm.
    assert 1e-3 < peaks[0] < 1e-2, peaks
    # Every iteration lowers the RMS error from the first move on; the peak (which a
    # stall of the loaded machine in one trial can raise) ends well below PD alone.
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


GANTRY = ['gantry_x', 'gantry_y']
#: gantry_y: a heavier axis (0.9 kg) on its own JTC gains; its law's kd = m / d [s]
#: (paper eq. 16 in N: m/(km·Kd) = m/d).
Y_MASS, Y_P, Y_D = 0.9, 2400.0, 50.0


def two_joint_reference(duration_s: float = 2.0) -> JointTrajectory:
    """gantry_x: the printer move; gantry_y: the same move scaled by -0.5."""
    from ilc_controller.jtc_learner_node import trajectory_msg
    from ilc_controller.jtc_trial import trial_command
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=0.001, duration_s=duration_s)
    scale = np.array([[1.0], [-0.5]])
    return trajectory_msg(trial_command(GANTRY, ref.dt, scale * ref.position,
                                        scale * ref.velocity, scale * ref.acceleration,
                                        np.zeros((2, ref.n))), effort=False)


def test_two_joint_jtc_loop_reduces_each_joints_error(launch_node, ros_node,
                                                      tmp_path: Path) -> None:
    """Two joints with different masses and gains, each learned by its own law from
    the 2-joint /joint_states: every joint's error falls (2 s reference, 3 iterations).
    """
    statuses = Statuses(ros_node)
    store_dir = tmp_path / 'store'
    ref_pub = ros_node.create_publisher(JointTrajectory, 'reference', qos.LATCHED)
    ref_pub.publish(two_joint_reference())
    sim = launch_node(spec(JTC_SIM, joint_names=GANTRY, disturbance_start_s=1.0,
                           thread_priority=50, gantry_y={'mass_kg': Y_MASS},
                           gains={'gantry_y': {'p': Y_P, 'd': Y_D}}))
    learner = launch_node(spec(JTC_LEARNER, joint_names=GANTRY, iterations=3,
                               storage_dir=str(store_dir), settle_s=0.5, max_refusals=5,
                               gantry_y={'jtc_p': Y_P, 'jtc_d': Y_D, 'kd_s': Y_MASS / Y_D}))
    deadline = STARTUP_S + 8 * 6.0 + 60.0
    wait_until(lambda: statuses.state() in (JtcLearnerStatus.DONE, JtcLearnerStatus.FAILED),
               deadline, poll_s=0.05, what='jtc_learner state done')
    last = statuses.last()
    assert last.state == JtcLearnerStatus.DONE, statuses.msgs[-3:]
    assert sim.is_running() and learner.is_running()
    assert list(last.joint_names) == GANTRY
    store = TrialStore(store_dir)
    assert store.indices() == [0, 1, 2, 3]
    errors = [store.load(k)['e'] for k in range(4)]
    assert all(e.shape == (2, 2000) for e in errors)
    peaks = np.array([np.max(np.abs(e), axis=1) for e in errors])       # (trial, joint)
    rms = np.array([moving_rms(store.load(k)) for k in range(4)])   # (trial, joint)
    assert list(last.last_max_abs_error_per_joint_m) == peaks[3].tolist(), last
    assert last.last_max_abs_error_m == peaks[3].max(), last
    for j in range(2):
        # PD alone lags by mm; each iteration lowers the joint's RMS error from the
        # first move on, and its peak ends well below PD alone
        assert 1e-4 < peaks[0, j] < 1e-2, peaks
        assert rms[1, j] < rms[0, j] and rms[2, j] < rms[1, j] and rms[3, j] < rms[2, j], rms
        assert peaks[3, j] < 0.2 * peaks[0, j], peaks
