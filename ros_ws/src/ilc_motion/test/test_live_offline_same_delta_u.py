"""The live jtc_learner and the offline learn_from_bag are one learner: the same trial
(the trajectory the node sent, the joint_states a JTC stand-in answered with) gives
the same Δu_{k+1} in the node and in the NEXT.npy of learn_from_bag on its bag.

The node runs in-process (its callbacks called directly, no ROS graph): what it
publishes is captured.
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('rosbags')

from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from ilc_controller.jtc_learner_node import JTCLearnerNode, trajectory_msg  # noqa: E402
from ilc_controller.jtc_trial import trial_command  # noqa: E402
from ilc_motion.jtc_bags import Trajectory, _from_msg  # noqa: E402
from ilc_motion_common import jtc_topics  # noqa: E402
from ilc_model.simulation import SliderSimulation  # noqa: E402
from ilc_model.slider import LinearFrictionPlant  # noqa: E402
from slider_sim.jtc import JTCGains, JTCStandIn  # noqa: E402
from slider_sim.jtc_trajectory import SampledTrajectory  # noqa: E402

from test_jtc_learn_from_bag import G, MS, reference_rows, trial_bag  # noqa: E402


class Capture:
    """Stands in for the node's trajectory publisher: a subscriber, the messages kept."""

    def __init__(self) -> None:
        self.sent: list = []

    def get_subscription_count(self) -> int:
        return 1

    def publish(self, msg) -> None:
        self.sent.append(msg)

    @property
    def topic_name(self) -> str:
        return '/' + jtc_topics.trajectory_topic()


def answer(traj: Trajectory, n: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The stand-in JTC's /joint_states for ``traj`` (start = its stamp), 0.3 ms off
    the start's grid, from 20 ms before to 60 ms past the reference.
    """
    dt = 0.001
    sim = SliderSimulation(LinearFrictionPlant.rigid(), dt, 10)
    jtc = JTCStandIn([sim], list(traj.names), [JTCGains(jtc_topics.DEFAULT_GAIN_P_N_PER_M,
                                                        jtc_topics.DEFAULT_GAIN_D_NS_PER_M)],
                     5.7)
    jtc.set_trajectory(SampledTrajectory(traj.tfs_ns, traj.positions, traj.velocities,
                                         traj.accelerations, traj.effort,
                                         start_ns=traj.start_ns))
    t0 = traj.start_ns - 20 * MS + 300_000
    out = []
    for k in range(n + 60):
        ys, vs, _ = jtc.update(k, t0 + k * MS)
        out.append((t0 + k * MS, ys, vs))
    return out


@pytest.fixture(scope='module')
def learn_from_bag(load_script) -> ModuleType:
    return load_script('learn_from_bag')


def test_live_node_and_offline_tool_learn_the_same_delta_u(learn_from_bag: ModuleType,
                                                           tmp_path: Path) -> None:
    dt, r, rd, rdd = reference_rows()
    n = r.shape[1]
    rclpy.init()
    try:
        node = JTCLearnerNode()
        capture = Capture()
        node._traj_pub = capture
        node._on_reference(trajectory_msg(trial_command(['slider'], dt, r, rd, rdd,
                                                        np.zeros_like(r)), effort=False))
        [sent0] = capture.sent                         # trial 0: Δu = 0, stamped
        traj0 = _from_msg(sent0, 0)
        assert traj0.start_ns > 0
        states = answer(traj0, n)
        for t, ys, vs in states:
            msg = JointState(name=['slider'], position=[float(ys[0])], velocity=[float(vs[0])])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            node._on_joint_state(serialize_message(msg))
        assert node._recorder.due(node._window.record_to_ns + 1, 0.0)   # wait_s 0: over
        node._finish_trial()
        live = np.array(node._delta_u)                 # Δu_1 the node learned [N]
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert live.shape == (1, n) and np.max(np.abs(live)) > 0.1
    bag = trial_bag(tmp_path, traj0, states)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'next')] + G) == 0
    offline = np.load(tmp_path / 'next.npy')
    np.testing.assert_allclose(offline, live, rtol=0, atol=1e-9)
