"""Helper of test_two_hosts.py: run one lockstep trial and write its data as JSON.

Started by the test (possibly with ``ip netns exec``) in the ROS domain and
discovery environment it is given; the test process itself never joins the
namespaces. Waits, with deadlines, until the learner's Δu tagged 0 is here and
slider_sim + pd_controller subscribe to ``trial/start``, starts trial 0, waits for
its trial data and the learned Δu tagged 1, and writes
``{"health": {...}, "signals": {name: [...]}, "delta_u_1": [...]}`` (floats round-trip
exactly through JSON).

Usage: two_hosts_probe.py OUT.json [--timeout S]
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from ilc_interfaces.msg import Feedforward, TrialData, TrialStart

from ilc_motion_common.graph_guard import trial_start_msg

from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import read_feedforward, read_trial_data


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('out')
    parser.add_argument('--timeout', type=float, default=60.0)
    args = parser.parse_args()
    deadline = time.monotonic() + args.timeout
    rclpy.init()
    node = rclpy.create_node('two_hosts_probe')
    cond = threading.Condition()
    got: dict = {'ff': {}, 'trial': {}}

    def on_ff(msg) -> None:
        ff = read_feedforward(msg)
        with cond:
            got['ff'][ff.trial] = ff.values.tolist()
            cond.notify_all()

    def on_trial(msg) -> None:
        data = read_trial_data(msg)
        h = data.health
        health = {'phase': data.phase, 'valid': h.valid, 'lost': h.lost, 'dup': h.dup,
                  'stale': h.stale, 'bad': h.bad}
        with cond:
            got['trial'][data.trial] = (health, {n: v.tolist() for n, v in data.signals.items()})
            cond.notify_all()

    node.create_subscription(Feedforward, topics.FEEDFORWARD, on_ff, qos.LATCHED)
    node.create_subscription(TrialData, topics.TRIAL_DATA, on_trial, qos.LATCHED)
    start = node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()

    def wait(predicate, what: str) -> None:
        with cond:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f'two_hosts_probe: timed out waiting for {what}')
                cond.wait(min(remaining, 0.05))

    try:
        wait(lambda: 0 in got['ff'], 'Δu tagged 0 from ilc_learner')
        wait(lambda: start.get_subscription_count() >= 2,
             'slider_sim and pd_controller on trial/start')
        t0 = time.monotonic()
        start.publish(trial_start_msg(0, 0))
        wait(lambda: 0 in got['trial'], 'trial data 0')
        wall = time.monotonic() - t0
        wait(lambda: 1 in got['ff'], 'Δu tagged 1 from ilc_learner')
        health, signals = got['trial'][0]
        with open(args.out, 'w') as fh:
            json.dump({'health': health, 'signals': signals, 'delta_u_1': got['ff'][1],
                       'wall_s': wall}, fh)
    finally:
        stop.set()
        thread.join(timeout=5.0)   # never leave a thread inside rcl at exit
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
