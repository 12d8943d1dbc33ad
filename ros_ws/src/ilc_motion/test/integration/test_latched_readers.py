"""A foreign latched writer cannot hide the graph's latched message from a reader.

Found from outside: a foreign node in the run's domain published an untagged
reference, latched, and the orchestrator stopped with "graph not ready after 60 s:
no reference received from trajectory_server". At a match every TRANSIENT_LOCAL
writer delivers its last sample at once; a reader of depth 1 kept the one that came
last, so about half the matches lost the real reference (the key check then refused
the foreign one). The readers of latched topics use ``qos.LATCHED_READER`` (depth 10).
"""
from __future__ import annotations

import time

import numpy as np
import pytest

MATCHES = 10          # with a depth-1 reader each loses the real reference with p ≈ 0.5
DEADLINE_S = 10.0     # per match: discovery of a new participant + delivery


@pytest.fixture
def two_latched_references(domain_id, tmp_path):
    """Two latched writers on ``reference``: the graph's (tagged with the run's key)
    and a foreign one (untagged, another joint). Yields (key, real_n_samples).
    """
    import rclpy
    from ilc_motion_common import qos, topics
    from ilc_motion_common.graph_auth import create_key_file
    from ilc_motion_common.reference_msg import reference_to_msg
    from trajectory_msgs.msg import JointTrajectory
    key = create_key_file(tmp_path / 'graph.key')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    real = rclpy.create_node('trajectory_server', context=context)
    foreign = rclpy.create_node('slider_sim', context=context)
    n = 50
    t = np.arange(n) * 1e-3
    real.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED).publish(
        reference_to_msg(1e-3, t, np.ones(n), np.zeros(n), key))
    foreign.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED).publish(
        reference_to_msg(1e-3, t[:20], np.ones(20), np.zeros(20),
                         joint_names=['gantry_x']))
    try:
        yield key, n
    finally:
        real.destroy_node()
        foreign.destroy_node()
        rclpy.try_shutdown(context=context)


def test_control_node_gets_the_real_reference_at_every_match(domain_id,
                                                             two_latched_references):
    """The orchestrator's control node, created anew ``MATCHES`` times, gets the
    graph's reference every time (the foreign one is refused).
    """
    import rclpy
    from ilc_motion.control import _Control
    from ilc_motion_common.executors import fast_executor
    key, n = two_latched_references
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    missed = []
    try:
        for i in range(MATCHES):
            control = _Control(context, key)
            executor = fast_executor(context)
            executor.add_node(control.node)
            deadline = time.monotonic() + DEADLINE_S
            while control.reference is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if control.reference is None:
                missed.append(i)
            else:
                assert control.reference.n == n
            executor.shutdown(timeout_sec=1.0)
            control.node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert not missed, f'the real reference was lost at matches {missed} of {MATCHES}'
