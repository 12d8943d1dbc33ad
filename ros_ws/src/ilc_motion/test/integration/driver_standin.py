"""A ros2_control driver stand-in for the real-driver tests: a plain rclpy process that
knows nothing of the graph key (no project import).

It acts as a joint_trajectory_controller (effort interface) with joint_state_broadcaster:
it takes ``joint_trajectory_controller/joint_trajectory`` and, for each trajectory,
publishes ``joint_states`` (sensor_msgs/JointState, ``header.frame_id`` '', as the
broadcaster sends it) of one prismatic joint ``slider``: a 1 kg mass with viscous friction
2 N·s/m under the PD p·e + d·ė (p 1184.46 N/m, d 23.37 N·s/m) plus the point's effort
and a constant 1 N load, stamped at the trajectory's start + n·dt (dt 1 ms) over its points
and 20 ms more. The samples are computed at once and published as fast as the writer
takes them (the learner reads stamps, not arrival times). No controller_state: its type,
control_msgs/JointTrajectoryControllerState, is not among the pinned ROS packages, and
jtc_learner does not read it.

Run: ``python driver_standin.py`` in the test's ROS domain; it prints ``ready`` once its
endpoints exist.
"""
from __future__ import annotations

import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

DT_NS = 1_000_000
P, D, MASS, FRICTION, LOAD = 1184.46, 23.37, 1.0, 2.0, 1.0
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


def respond(r: np.ndarray, rd: np.ndarray, effort: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions [m] and velocities [m/s] of the mass over the points (semi-implicit Euler)."""
    dt = DT_NS * 1e-9
    y, v = float(r[0]), 0.0
    ys, vs = np.empty(len(r)), np.empty(len(r))
    for n in range(len(r)):
        ys[n], vs[n] = y, v
        force = P * (r[n] - y) + D * (rd[n] - v) + effort[n] - FRICTION * v - LOAD
        v += dt * force / MASS
        y += dt * v
    return ys, vs


class DriverStandIn(Node):
    def __init__(self) -> None:
        super().__init__('driver_standin')
        self._js = self.create_publisher(JointState, 'joint_states', STREAM)
        self.create_subscription(JointTrajectory, 'joint_trajectory_controller/joint_trajectory',
                                 self._on_trajectory, 10)

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        pts = msg.points[:-1]                 # the last point is the release point
        r = np.array([p.positions[0] for p in pts])
        rd = np.array([p.velocities[0] for p in pts])
        effort = np.array([p.effort[0] if p.effort else 0.0 for p in pts])
        extra = 20
        y, v = respond(np.append(r, [r[-1]] * extra), np.append(rd, [0.0] * extra),
                       np.append(effort, [0.0] * extra))
        start = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        for n in range(len(y)):
            js = JointState(name=['slider'], position=[float(y[n])], velocity=[float(v[n])],
                            effort=[0.0])
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(start + n * DT_NS,
                                                                  1_000_000_000)
            self._js.publish(js)


def main() -> int:
    rclpy.init()
    node = DriverStandIn()
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
