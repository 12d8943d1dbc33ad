"""Helper of test_interfaces.py: publish one sample of each ilc_interfaces message.

Publishes interfaces_samples.samples() latched (reliable, transient local) on
interfaces_samples.topic(name), in the ROS domain of its environment, prints
``ready`` and keeps the publishers alive until its standard input closes.
"""
from __future__ import annotations

import sys

import rclpy

from interfaces_samples import NAMES, samples, topic

from ilc_motion_common import qos


def main() -> int:
    rclpy.init()
    node = rclpy.create_node('interfaces_publisher')
    try:
        messages = samples()
        publishers = [node.create_publisher(type(messages[name]), topic(name), qos.LATCHED)
                      for name in NAMES]
        for name, publisher in zip(NAMES, publishers):
            publisher.publish(messages[name])
        print('ready', flush=True)
        sys.stdin.read()  # until the test closes the pipe
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
