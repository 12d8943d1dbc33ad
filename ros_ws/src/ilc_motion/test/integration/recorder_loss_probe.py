"""A BagRecorder in a process of its own, for test_recorder's loss test.

  python recorder_loss_probe.py DOMAIN_ID BAG_DIR TOPIC

Records ``TOPIC`` (sensor_msgs/JointState, reliable, volatile; the recorder's reader
history as in production) into a bag at BAG_DIR, prints ``ready`` once the bag is
open, records until its stdin is closed, waits until the bag's count has not grown
for 2 s after DDS reported a loss, or for 10 s (deadline 60 s), closes the bag and
prints its summary as one JSON line.
The test stops this process (SIGSTOP) while it publishes, so the writer's history
moves on past samples the recorder has not got.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from ilc_motion.executor_thread import ExecutorThread, make_executor
from ilc_motion.recorder import BagRecorder
from ilc_motion.recorder_topics import TopicSpec


def main() -> int:
    domain_id, bag_dir, topic = int(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    profile = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    recorder = BagRecorder(topics=[TopicSpec(topic, 'sensor_msgs/msg/JointState', profile,
                                             stamped=True)], context=context)
    executor = make_executor(context)
    executor.add_node(recorder)  # serves the message_lost events
    spinner = ExecutorThread(executor).start()
    try:
        recorder.start_bag(bag_dir)
        print('ready', flush=True)
        sys.stdin.read()
        last, since, deadline = -1, time.monotonic(), time.monotonic() + 60.0
        while time.monotonic() < deadline:
            # quiet for 2 s once DDS reported the loss, else for 10 s: the writer's gap
            # may reach the reader only with its next periodic heartbeat (3 s in Fast DDS)
            quiet = 2.0 if recorder.messages_lost.get(topic, 0) else 10.0
            if time.monotonic() - since >= quiet:
                break
            count = recorder.bag_count(topic)
            if count != last:
                last, since = count, time.monotonic()
            time.sleep(0.05)
        summary = recorder.close_bag()
        assert summary is not None
        print(json.dumps({'count': summary.count(topic), 'messages_lost': summary.messages_lost,
                          'errors': summary.errors}), flush=True)
    finally:
        spinner.stop()
        recorder.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
