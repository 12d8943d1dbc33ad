"""A process outside the graph that holds the run's key and sends a second Δu_k.

Usage: ``python keyed_feedforward_sender.py DOMAIN KEY_FILE K MODE VALUE``: a node named
'intruder' in ROS domain DOMAIN waits for the learner's Δu_K on ``ilc/feedforward``,
then publishes, ``--delay-ms`` after it arrived, a second feed-forward tagged K with the
key's tag: the learner's values + VALUE [A] (MODE ``offset``) or VALUE everywhere (MODE
``fill``). It prints ``sent`` and stays in the graph (its latched message with it) until
its stdin closes; it prints the key/values of trial K's last ``/diagnostics`` status
then (``diagnostics {...}``).
"""
from __future__ import annotations

import argparse
import sys
import threading
import time

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('domain', type=int)
    parser.add_argument('key_file')
    parser.add_argument('trial', type=int)
    parser.add_argument('mode', choices=('offset', 'fill'))
    parser.add_argument('value', type=float)
    parser.add_argument('--delay-ms', type=float, default=5.0)
    parser.add_argument('--timeout-s', type=float, default=30.0)
    args = parser.parse_args()

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from ilc_interfaces.msg import Feedforward
    from rclpy.executors import SingleThreadedExecutor

    from ilc_motion_common import qos, topics
    from ilc_motion_common.array_codec import feedforward_authentic, read_feedforward
    from ilc_motion_common.graph_auth import load_key
    from ilc_motion_common.messages import feedforward_message

    key = load_key(args.key_file)
    rclpy.init(domain_id=args.domain)
    node = rclpy.create_node('intruder')
    pub = node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    got = threading.Event()
    genuine: list[np.ndarray] = []

    def on_ff(msg: Feedforward) -> None:
        if msg.trial == args.trial and feedforward_authentic(msg, key) and not genuine:
            genuine.append(read_feedforward(msg).values)
            got.set()

    node.create_subscription(Feedforward, topics.FEEDFORWARD, on_ff, qos.LATCHED)
    diagnostics: dict[str, str] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {v.key: v.value for v in status.values}
            if values.get('trial') == str(args.trial):
                diagnostics.clear()
                diagnostics.update(values)

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    if not got.wait(args.timeout_s):
        print(f'no Δu_{args.trial} from the learner in {args.timeout_s} s', flush=True)
        return 1
    time.sleep(args.delay_ms / 1e3)   # "a few ms after the learner's"
    learner = genuine[0]
    values = learner + args.value if args.mode == 'offset' else np.full_like(learner,
                                                                             args.value)
    pub.publish(feedforward_message(args.trial, values, key))
    print('sent', flush=True)
    sys.stdin.read()                  # until the test closes our stdin
    print(f'diagnostics {diagnostics!r}', flush=True)
    executor.shutdown(timeout_sec=2.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
