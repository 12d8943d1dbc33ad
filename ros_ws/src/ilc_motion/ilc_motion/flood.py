"""A foreign publisher that floods the graph's input topics (a fault from outside).

:class:`Flood` is a plain rclpy node (``flooder``, its own context, no graph key) in
a run's domain that publishes well-formed but untagged messages on every topic a node
of the graph reads, at ``rate_hz`` messages per second on each, with the QoS of the
topic's own writers (so every reader matches it): a trial/start of trial 4294967295, a
reference, a feed-forward of 1e6 A, trial data, states, commands of 1e3 A and a
command timing. Each message is serialized once and published as bytes, so the
sender's cost stays far below the receivers', each topic from its own thread: a
reliable reader that keeps every sample (the latched readers, ``qos.LATCHED_READER``)
makes a writer wait when it is full, so the rate a topic reaches is the rate its
slowest reader takes (:meth:`Flood.achieved_hz`). The graph must refuse all of them
and run as without them (issue 24, item 3).

:class:`FloodProcess` runs a :class:`Flood` in a process of its own (``python -m
ilc_motion.flood``, driven over its stdin and stdout), as a foreign node would be: its
threads then take none of the graph's processes' CPU or interpreter lock.
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from typing import IO, Any

#: Topics flooded (the graph's inputs: what a node of the graph subscribes to).
FLOODED_TOPICS = ('trial/start', 'reference', 'ilc/feedforward', 'ilc/trial_data',
                  'slider/state', 'slider/command', 'slider/command_timing')


def _messages(n_values: int) -> dict[str, tuple[Any, Any, bytes]]:
    """(type, writer QoS, serialized message) per flooded topic."""
    import numpy as np
    from ilc_interfaces.msg import CommandTiming, TrialData
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ilc_motion_common import qos, topics
    from ilc_motion_common.graph_guard import trial_start_msg
    from ilc_motion_common.messages import feedforward_message
    from ilc_interfaces.msg import Feedforward, TrialStart
    state = JointState(name=[topics.SLIDER_JOINT], position=[1.0], velocity=[0.0],
                       effort=[0.0])
    state.header.frame_id = '1'
    command = JointState(name=[topics.MOTOR_JOINT], effort=[1e3])
    command.header.frame_id = '1'
    reference = JointTrajectory(joint_names=[topics.SLIDER_JOINT], points=[
        JointTrajectoryPoint(positions=[0.0], velocities=[0.0], accelerations=[0.0]),
        JointTrajectoryPoint(positions=[1.0], velocities=[0.0], accelerations=[0.0])])
    reference.points[1].time_from_start.nanosec = 1_000_000
    data = TrialData(trial=1)
    data.header.frame_id = '1'
    built = {
        topics.TRIAL_START: (TrialStart, qos.STREAM, trial_start_msg(4294967295, 1 << 31)),
        topics.REFERENCE: (JointTrajectory, qos.LATCHED, reference),
        topics.FEEDFORWARD: (Feedforward, qos.LATCHED,
                             feedforward_message(1, np.full(n_values, 1e6))),
        topics.TRIAL_DATA: (TrialData, qos.LATCHED, data),
        topics.SLIDER_STATE: (JointState, qos.SAMPLE_WRITER, state),
        topics.SLIDER_COMMAND: (JointState, qos.SAMPLE_WRITER, command),
        topics.COMMAND_TIMING: (CommandTiming, qos.LATCHED, CommandTiming(trial=1)),
    }
    return {t: (kind, profile, serialize_message(msg)) for t, (kind, profile, msg)
            in built.items()}


class Flood:
    """Publishes ``rate_hz`` untagged messages a second on each of ``topics``
    (default :data:`FLOODED_TOPICS`) in ``domain_id`` while running
    (:meth:`start` / :meth:`stop`); :attr:`sent` counts them per topic.

    Args:
        domain_id: the run's ROS_DOMAIN_ID.
        rate_hz: messages per second on each topic.
        n_values: values of the flooded feed-forward.
    """

    def __init__(self, domain_id: int, rate_hz: float = 1000.0,
                 topics: tuple[str, ...] = FLOODED_TOPICS, n_values: int = 10) -> None:
        import rclpy

        from .ros_context import new_context
        self.rate_hz = float(rate_hz)
        self.context = new_context(domain_id)
        self.node = rclpy.create_node('flooder', context=self.context)
        built = _messages(n_values)
        self._pubs = [(t, self.node.create_publisher(built[t][0], t, built[t][1]), built[t][2])
                      for t in topics]
        self.sent = dict.fromkeys(topics, 0)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.started_at: float | None = None
        self.stopped_at: float | None = None

    def matched(self, readers: int = 1, skip: tuple[str, ...] = ()) -> bool:
        """Every flooded topic but ``skip`` has at least ``readers`` matched
        subscriptions (composed: nobody reads slider/state and slider/command over DDS).
        """
        return all(p.get_subscription_count() >= readers for t, p, _ in self._pubs
                   if t not in skip)

    def readers(self) -> dict[str, tuple[int, int]]:
        """Per flooded topic: (readers on the graph, readers matched with the flood)."""
        return {t: (self.node.count_subscribers(t), p.get_subscription_count())
                for t, p, _ in self._pubs}

    def start(self) -> 'Flood':
        self._stop.clear()
        self.started_at = time.monotonic()
        self._threads = [threading.Thread(target=self._run, args=(topic, pub, raw),
                                          name=f'flood {topic}', daemon=True)
                         for topic, pub, raw in self._pubs]
        for thread in self._threads:
            thread.start()
        return self

    def _run(self, topic: str, pub: Any, raw: bytes) -> None:
        period = 1.0 / self.rate_hz
        start = time.monotonic()
        n = 0
        while not self._stop.is_set():
            pub.publish(raw)
            self.sent[topic] += 1
            n += 1
            # catch up after a late tick (the rate is a total, not a period)
            delay = start + n * period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)

    def achieved_hz(self) -> dict[str, float]:
        """Messages per second sent on each topic over the flood so far."""
        if self.started_at is None:
            return dict.fromkeys(self.sent, 0.0)
        span = max((self.stopped_at or time.monotonic()) - self.started_at, 1e-9)
        return {topic: sent / span for topic, sent in self.sent.items()}

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5.0)
        if self.stopped_at is None and self.started_at is not None:
            self.stopped_at = time.monotonic()

    def close(self) -> None:
        import rclpy
        self.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class FloodProcess:
    """A :class:`Flood` in a child process (same arguments); :meth:`start` once it has
    matched, :meth:`stop` returns what it sent (also :attr:`sent`, :meth:`achieved_hz`).

    Args:
        domain_id, rate_hz: as :class:`Flood`.
        skip: topics whose readers it does not wait for (composed: nobody reads
            slider/state and slider/command over DDS).
        match_timeout_s: how long the child waits for a reader on every topic [s].
        in_partition: False (default): the child leaves the run's DDS partition
            (:mod:`.dds_partition`), as a foreign node would be; True: it joins it too.
        require_match: :meth:`start` raises when the child has not matched every reader;
            False: it floods anyway (a flood from outside the run's partition matches none).
    """

    def __init__(self, domain_id: int, rate_hz: float = 1000.0, skip: tuple[str, ...] = (),
                 match_timeout_s: float = 15.0, in_partition: bool = False,
                 require_match: bool = True) -> None:
        from .dds_partition import outside_environment
        self.rate_hz = float(rate_hz)
        self.require_match = require_match
        self.readers: dict[str, list[int]] = {}
        self.cpu_s = 0.0   # the flood's own CPU time (all its threads) [s]
        self.sent: dict[str, int] = {}
        self.span_s = 0.0
        self._child = subprocess.Popen(
            [sys.executable, '-m', 'ilc_motion.flood', str(domain_id), str(rate_hz),
             str(match_timeout_s), *skip],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            env=None if in_partition else outside_environment())

    def _line(self) -> str:
        out: IO[str] | None = self._child.stdout
        return out.readline().strip() if out is not None else ''

    def start(self) -> 'FloodProcess':
        """Wait for the child to match every reader, then start the flood."""
        ready = self._line()
        if ready != 'matched' and self.require_match:
            raise RuntimeError(f'the flood process did not match its readers: {ready!r}')
        self._send('start')
        return self

    def _send(self, line: str) -> None:
        if self._child.stdin is not None:
            self._child.stdin.write(line + '\n')
            self._child.stdin.flush()

    def stop(self) -> dict[str, int]:
        """Stop the flood; messages sent per topic."""
        if self._child.poll() is None and not self.sent:
            self._send('stop')
            report = json.loads(self._line() or '{}')
            self.sent, self.span_s = report.get('sent', {}), report.get('span_s', 0.0)
            self.readers = report.get('readers', {})
            self.cpu_s = report.get('cpu_s', 0.0)
        return self.sent

    def achieved_hz(self) -> dict[str, float]:
        """Messages per second sent on each topic over the flood."""
        return {t: n / max(self.span_s, 1e-9) for t, n in self.sent.items()}

    def close(self) -> None:
        """Stop the flood and end the child (killed after 10 s)."""
        try:
            self.stop()
        except (OSError, ValueError):
            pass
        try:
            self._child.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            self._child.kill()
            self._child.communicate()


def main(argv: list[str] | None = None) -> int:
    """The child of :class:`FloodProcess`: ``DOMAIN RATE_HZ MATCH_TIMEOUT_S [SKIP...]``;
    prints ``matched`` (or ``unmatched``), floods from a ``start`` line on stdin until
    a ``stop`` line (or stdin's end), then prints its counts and, per topic, the most
    readers on the graph and matched seen at its start and at its stop
    (:meth:`Flood.readers`) and its own CPU time over the flood as JSON.
    """
    args = sys.argv[1:] if argv is None else argv
    flood = Flood(int(args[0]), float(args[1]))
    try:
        deadline = time.monotonic() + float(args[2])
        while not flood.matched(1, tuple(args[3:])) and time.monotonic() < deadline:
            time.sleep(0.02)
        print('matched' if flood.matched(1, tuple(args[3:])) else 'unmatched', flush=True)
        if sys.stdin.readline().strip() != 'start':
            return 1
        at_start, cpu_s = flood.readers(), time.process_time()
        flood.start()
        sys.stdin.readline()
        readers = {t: [max(a, b) for a, b in zip(at_start[t], now)]   # the most seen
                   for t, now in flood.readers().items()}
        flood.stop()
        span = (flood.stopped_at or 0.0) - (flood.started_at or 0.0)
        print(json.dumps({'sent': flood.sent, 'span_s': span, 'readers': readers,
                          'cpu_s': time.process_time() - cpu_s}), flush=True)
    finally:
        flood.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
