"""Benchmarks 1 and 1b (``make bench``): rclpy ping-pong of sensor_msgs/JointState
between two processes, and between two nodes of one process on one EventsExecutor:
round trips/s, the ceilings for a lockstep step.
"""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

from ilc_motion.launcher import (
    ros_environment,
)

#: The benchmarks' entry point: the child processes run it with ``--role``.
RUNNER = Path(__file__).resolve().with_name('run_benchmarks.py')


# -- 1. ping-pong ------------------------------------------------------------------------

def pingpong_role(role: str, round_trips: int) -> None:
    """Child process: ``pong`` echoes ``ping`` -> ``pong``; ``ping`` times the round trips
    and prints ``round_trips_per_s <value>``; ``inproc`` is ``ping`` with the pong side
    as a second node of this process, on the same executor.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('bench_ping' if role == 'inproc' else f'bench_{role}')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    executor = EventsExecutor()
    executor.add_node(node)
    if role == 'inproc':
        pong = rclpy.create_node('bench_pong')
        echo = pong.create_publisher(JointState, 'pong', qos)
        pong.create_subscription(JointState, 'ping', echo.publish, qos)
        executor.add_node(pong)
    if role == 'pong':
        pub = node.create_publisher(JointState, 'pong', qos)
        node.create_subscription(JointState, 'ping', pub.publish, qos)
        from rclpy.executors import ExternalShutdownException
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass  # the parent's SIGINT: rclpy's handler shuts the context down
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        return
    pub = node.create_publisher(JointState, 'ping', qos)
    msg = JointState(name=['slider'], position=[0.0], velocity=[0.0], effort=[0.0])
    state = {'count': 0, 't_end': 0.0}
    done = threading.Event()

    def on_pong(reply: JointState) -> None:
        state['count'] += 1
        if state['count'] >= round_trips:
            state['t_end'] = time.perf_counter()
            done.set()
            return
        msg.header.stamp.nanosec = state['count']
        pub.publish(msg)

    sub = node.create_subscription(JointState, 'pong', on_pong, qos)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and \
            time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    if role == 'ping':
        time.sleep(0.5)  # let the pong side's own discovery settle too
    t0 = time.perf_counter()
    pub.publish(msg)
    while not done.is_set() and time.monotonic() < deadline + 60.0:
        executor.spin_once(timeout_sec=0.5)
    rate = state['count'] / (state['t_end'] - t0) if done.is_set() else 0.0
    print(f'round_trips_per_s {rate:.1f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_pingpong(domain_id: int, round_trips: int) -> float:
    """Round trips/s between two processes."""
    env = ros_environment(domain_id)
    me = [sys.executable, str(RUNNER)]
    pong = subprocess.Popen(me + ['--role', 'pong'], env=env, start_new_session=True)
    try:
        out = subprocess.run(me + ['--role', 'ping', '--round-trips', str(round_trips)],
                             env=env, capture_output=True, text=True, timeout=120)
    finally:
        pong.send_signal(2)
        try:
            pong.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pong.kill()
    for line in out.stdout.splitlines():
        if line.startswith('round_trips_per_s'):
            return float(line.split()[1])
    raise RuntimeError(f'ping-pong failed:\n{out.stdout}\n{out.stderr}')


# -- 1b. in-process ping-pong ----------------------------------------------------------------

def bench_inprocess_pingpong(domain_id: int, round_trips: int) -> float:
    """Round trips/s between two nodes in one process, on one EventsExecutor (the
    same messages, QoS and loop as :func:`bench_pingpong`).
    """
    out = subprocess.run([sys.executable, str(RUNNER), '--role', 'inproc',
                          '--round-trips', str(round_trips)],
                         env=ros_environment(domain_id), capture_output=True, text=True,
                         timeout=120)
    for line in out.stdout.splitlines():
        if line.startswith('round_trips_per_s') and float(line.split()[1]) > 0:
            return float(line.split()[1])
    raise RuntimeError(f'in-process ping-pong failed:\n{out.stdout}\n{out.stderr}')
