"""Write a bag of one trial of a simulated robot, as your robot's would be recorded.

    scripts/ros_env.sh python scripts/demo_jtc_bag.py --out BAG [--duration-s 2.0]
        [--delta-u NEXT.npy]

What ``ros2 bag record /joint_states /joint_trajectory_controller/joint_trajectory``
records on a robot with a joint_trajectory_controller (effort interface), made without
a robot.

Input: the options only, and optionally --delta-u NEXT.npy. The trial: one joint
``slider`` (the paper's slider, 0.3 kg) under the JTC stand-in's PD (p = 1184.46 N/m,
d = 23.37 N·s/m, ``slider_sim.jtc``, no ROS graph), following the printer reference of
--duration-s [s] at dt = 1 ms, with --delta-u as the trajectory's effort feed-forward
[N] (a ``NEXT.npy`` of scripts/learn_from_bag.py: shape (1, N); default none). Use it
to try scripts/learn_from_bag.py before you have a bag of your own.

Output: BAG, a rosbag2 (MCAP) directory with /joint_trajectory_controller/joint_trajectory
(sec/nanosec stamps, positions [m], velocities [m/s], accelerations [m/s²], effort [N])
and /joint_states at 1 kHz (positions [m], velocities [m/s]). Prints max|e| [m] of the
trial.

Exit codes: 0 written; 1 an unreadable --delta-u file (a traceback); 2 bad arguments
(argparse: BAG exists, a --delta-u of another shape).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
from typing import Sequence

import numpy as np

MS = 1_000_000
START_NS = 1_700_000_000 * 1_000_000_000     # the trajectory's start [ns]
STATES = '/joint_states'


def simulate(duration_s: float, delta_u: np.ndarray | None):
    """One trial through the pure JTC stand-in: the commanded Trajectory, the joint
    states [(stamp ns, positions, velocities)] and max|e| [m] over the reference.
    """
    from ilc_controller.jtc_trial import trial_command
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant
    from ilc_motion.jtc_bags import Trajectory
    from ilc_motion_common import jtc_topics
    from slider_sim.jtc import JTCGains, JTCStandIn
    from slider_sim.jtc_trajectory import SampledTrajectory
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=0.001, duration_s=duration_s)
    r, rd, rdd = (a[None, :] for a in (ref.position, ref.velocity, ref.acceleration))
    du = np.zeros_like(r) if delta_u is None else delta_u
    cmd = trial_command(['slider'], ref.dt, r, rd, rdd, du, release_s=0.2)
    tfs = np.round(cmd.time_s * 1e9).astype(np.int64)
    jtc = JTCStandIn([SliderSimulation(LinearFrictionPlant.rigid(), ref.dt, 10)], ['slider'],
                     [JTCGains(jtc_topics.DEFAULT_GAIN_P_N_PER_M,
                               jtc_topics.DEFAULT_GAIN_D_NS_PER_M)], 5.7)
    jtc.set_trajectory(SampledTrajectory(tfs, cmd.positions, cmd.velocities,
                                         cmd.accelerations, cmd.effort, start_ns=START_NS))
    t0 = START_NS - 20 * MS
    states = [(t0 + k * MS, *jtc.update(k, t0 + k * MS)[:2]) for k in range(r.shape[1] + 60)]
    y = np.array([s[1][0] for s in states[20:20 + r.shape[1]]])
    traj = Trajectory(START_NS, START_NS - 500 * MS, ('slider',), tfs, cmd.positions,
                      cmd.velocities, cmd.accelerations, cmd.effort)
    return traj, states, float(np.max(np.abs(r[0] - y)))


def write_bag(out: Path, traj, states) -> None:
    """The trajectory and the joint states in one bag, in receive order."""
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.jtc_bags import write_trajectory_bag
    from ilc_motion.bag_writer import OpenBag
    from ilc_motion.recorder_topics import TopicSpec
    from ilc_motion_common import jtc_topics
    topic = '/' + jtc_topics.trajectory_topic()
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    with tempfile.TemporaryDirectory() as tmp:
        part_traj = write_trajectory_bag(Path(tmp) / 'traj', topic, traj, stamp_ns=traj.receive_ns)
        spec = TopicSpec(STATES, 'sensor_msgs/msg/JointState', QoSProfile(depth=10))
        part_js = Path(tmp) / 'js'
        bag = OpenBag(part_js, [(spec, STATES)])
        for t, ys, vs in states:
            msg = T['sensor_msgs/msg/JointState'](
                header=T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=t // 10**9, nanosec=t % 10**9),
                    frame_id=''),
                name=['slider'], position=np.asarray(ys, dtype=float),
                velocity=np.asarray(vs, dtype=float), effort=np.zeros(1))
            bag.write(STATES, t + 200_000,
                      bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState')))
        bag.close()
        both = OpenBag(out, [(TopicSpec(topic, 'trajectory_msgs/msg/JointTrajectory',
                                         QoSProfile(depth=10)), topic), (spec, STATES)])
        with AnyReader([part_traj, part_js], default_typestore=ts) as reader:
            for conn, stamp, raw in reader.messages():
                both.write(conn.topic, stamp, bytes(raw))
        both.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='demo_jtc_bag', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='\n\n'.join(__doc__.split('\n\n')[2:]) + '\n'
               'Example: scripts/ros_env.sh python scripts/demo_jtc_bag.py --out trial0 '
               '--duration-s 2')
    parser.add_argument('--out', type=Path, required=True, metavar='BAG',
                        help='bag directory to write (must not exist)')
    parser.add_argument('--duration-s', type=float, default=2.0, metavar='S',
                        help='reference length [s] (default 2.0)')
    parser.add_argument('--delta-u', type=Path, default=None, metavar='NEXT.npy',
                        help="feed-forward [N], shape (1, N): learn_from_bag.py's NEXT.npy")
    args = parser.parse_args(argv)
    if args.out.exists():
        parser.error(f'{args.out} exists')
    delta_u = None if args.delta_u is None else np.load(args.delta_u)
    n = int(round(args.duration_s / 1e-3))
    if delta_u is not None and delta_u.shape != (1, n):
        parser.error(f'--delta-u has shape {delta_u.shape}, the trial needs (1, {n})')
    traj, states, max_e = simulate(args.duration_s, delta_u)
    write_bag(args.out, traj, states)
    print(f'{args.out}: one trial, {len(states)} joint states, max|e| = {max_e:.3e} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
