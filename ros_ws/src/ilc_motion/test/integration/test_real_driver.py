"""Real-driver mode of jtc_learner (docs/REAL_DRIVER.md): a driver stand-in that knows
nothing of the graph key (driver_standin.py, a plain rclpy process) answers every
trajectory with untagged joint_states, as ros2_control's joint_state_broadcaster does.

- ``real_driver`` true: the learner takes the stand-in's states, learns and sends the
  next Δu; an untagged reference from another node is still refused.
- the default (false), with the same key: the stand-in's states are refused, nothing is
  learned.

Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from ilc_interfaces.msg import JtcLearnerStatus  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ilc_controller.trial_store import TrialStore  # noqa: E402
from ilc_motion.launcher import ros_environment, wait_until  # noqa: E402
from ilc_motion_common import jtc_topics, qos  # noqa: E402
from ilc_motion_common.graph_auth import create_key_file  # noqa: E402

from test_jtc_loop import JTC_LEARNER, JTC_SIM, Statuses  # noqa: E402
from test_nodes import STARTUP_S, TRAJ, spec  # noqa: E402

pytestmark = pytest.mark.filterwarnings('ignore::DeprecationWarning')

STANDIN = Path(__file__).with_name('driver_standin.py')
FINISHED = (JtcLearnerStatus.DONE, JtcLearnerStatus.FAILED)


@pytest.fixture
def driver(domain_id: int, tmp_path: Path) -> Iterator[subprocess.Popen]:
    """The driver stand-in in the test's domain, stopped (SIGINT, then harder) at the end."""
    log = open(tmp_path / 'driver_standin.log', 'w')
    proc = subprocess.Popen([sys.executable, str(STANDIN)], env=ros_environment(domain_id),
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    try:
        yield proc
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10.0)
        log.close()


def learner_spec(key: Path, store: Path, **extra):
    return spec(JTC_LEARNER, iterations=1, storage_dir=str(store), graph_key_file=str(key),
                start_delay_s=0.3, settle_s=0.1, wait_s=5.0, **extra)


def foreign_reference() -> JointTrajectory:
    """An untagged reference of the right joint, as any node in the domain could send."""
    from ilc_controller.jtc_learner_node import trajectory_msg
    from ilc_controller.jtc_trial import trial_command
    n = 300
    r = np.linspace(0.0, 0.01, n)
    return trajectory_msg(trial_command(['slider'], 0.001, r, np.gradient(r, 0.001),
                                        np.zeros(n), np.zeros(n)), effort=False)


def test_real_driver_mode_learns_from_an_untagged_driver(launch_node, ros_node, driver,
                                                         tmp_path: Path) -> None:
    key, store = tmp_path / 'graph.key', tmp_path / 'store'
    create_key_file(key)
    statuses = Statuses(ros_node)
    trajectories: list[JointTrajectory] = []
    ros_node.create_subscription(JointTrajectory, jtc_topics.trajectory_topic(),
                                 trajectories.append, 10)
    ref_pub = ros_node.create_publisher(JointTrajectory, 'reference', qos.LATCHED)
    ref_pub.publish(foreign_reference())
    learner = launch_node(learner_spec(key, store, real_driver=True))
    # The reference is not a driver's topic: untagged, it stays refused in driver mode.
    wait_until(lambda: 'REFUSED reference' in learner.log_text(), STARTUP_S + 10.0,
               what='the foreign reference refused')
    assert 'test_probe' in learner.log_text()          # the refusal names the sender
    assert not trajectories and statuses.state() == JtcLearnerStatus.WAITING
    launch_node(spec(TRAJ, duration_s=0.5, graph_key_file=str(key)))
    wait_until(lambda: statuses.state() in FINISHED, STARTUP_S + 60.0, poll_s=0.05,
               what='jtc_learner done')
    last = statuses.last()
    assert last.state == JtcLearnerStatus.DONE, statuses.msgs[-3:]
    assert (last.event, last.last_trial) == (JtcLearnerStatus.EVENT_LEARNED, 1), last
    assert learner.is_running() and driver.poll() is None
    # Trial 1 carried the learned Δu_1 in its effort: learned from the driver's states.
    efforts = [np.array([p.effort[0] for p in t.points]) for t in trajectories[:2]]
    assert len(trajectories) == 2 and not efforts[0].any(), efforts[0][:5]
    assert np.max(np.abs(efforts[1])) > 0.5, np.max(np.abs(efforts[1]))   # N (1 N load)
    trials = TrialStore(store)
    assert trials.indices() == [0, 1]
    peaks = [float(np.max(np.abs(trials.load(k)['e']))) for k in (0, 1)]
    assert peaks[1] < 0.5 * peaks[0], peaks


def test_default_mode_refuses_the_untagged_driver(launch_node, ros_node, driver,
                                                  tmp_path: Path) -> None:
    key, store = tmp_path / 'graph.key', tmp_path / 'store'
    create_key_file(key)
    statuses = Statuses(ros_node)
    launch_node(spec(TRAJ, duration_s=0.5, graph_key_file=str(key)))
    learner = launch_node(learner_spec(key, store, max_refusals=1))
    wait_until(lambda: statuses.state() in FINISHED, STARTUP_S + 60.0, poll_s=0.05,
               what='jtc_learner done')
    last = statuses.last()
    assert last.state == JtcLearnerStatus.FAILED, statuses.msgs[-3:]
    assert (last.event, last.event_trial) == (JtcLearnerStatus.EVENT_REFUSED, 0), last
    assert 'refused as not tagged with the graph key' in last.reason, last.reason
    assert TrialStore(store).indices() == []
    log = learner.log_text()
    # the refusal names the topic's publishers (the stand-in, or '(node not named yet)'
    # while discovery has not told its node name yet)
    assert 'REFUSED /joint_states (no graph key tag)' in log or \
        'REFUSED joint_states (no graph key tag)' in log, log[-2000:]
    assert 'publishers of joint_states' in log, log[-2000:]


def test_default_mode_learns_from_a_keyed_jtc_sim(launch_node, ros_node,
                                                  tmp_path: Path) -> None:
    """The simulated graph with every input guarded: jtc_sim given the key tags its
    joint_states, the learner (real_driver false) takes them and learns.
    """
    key, store = tmp_path / 'graph.key', tmp_path / 'store'
    create_key_file(key)
    statuses = Statuses(ros_node)
    launch_node(spec(TRAJ, duration_s=0.5, graph_key_file=str(key)))
    launch_node(spec(JTC_SIM, graph_key_file=str(key)))
    learner = launch_node(learner_spec(key, store, max_refusals=1))
    wait_until(lambda: statuses.state() in FINISHED, STARTUP_S + 60.0, poll_s=0.05,
               what='jtc_learner done')
    last = statuses.last()
    assert last.state == JtcLearnerStatus.DONE, statuses.msgs[-3:]
    assert TrialStore(store).indices() == [0, 1]
    assert 'REFUSED' not in learner.log_text()
