"""BagRecorder with the run's graph key: what another node publishes on the graph's
topics, well formed but without the key's tag, stays out of the bags (it used to be
recorded: docs/ERRORS.md, the orchestrator's recorder), counted and blamed on its
publisher; the graph's own messages are recorded byte for byte.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

KEY_BYTES = bytes(range(32))
N, DT_NS, TRIAL = 200, 1_000_000, 3


def _state(key, k: int, n: int, y: float, tagged: bool = True) -> bytes:
    from ilc_motion_common import joint_state_cdr
    from ilc_motion_common.graph_auth import sample_frame_id
    tag = key.state_tag(k, n * DT_NS, y, 0.0, 0.5) if tagged else None
    return joint_state_cdr.encode(*divmod(n * DT_NS, 10**9), sample_frame_id(k, tag),
                                  ['slider'], [y], [0.0], [0.5])


def _command(key, k: int, n: int, u: float) -> bytes:
    from ilc_motion_common import joint_state_cdr
    from ilc_motion_common.graph_auth import sample_frame_id
    return joint_state_cdr.encode(*divmod(n * DT_NS, 10**9),
                                  sample_frame_id(k, key.command_tag(k, n * DT_NS, u)),
                                  ['slider_motor'], [], [], [u])


class _Graph:
    """A recorder with the key, the graph's publishers (node 'slider_sim' for the
    states, 'pd_controller' for commands, 'ilc_learner' for feed-forwards) and an
    'intruder' node, in one private context spun by an executor thread.
    """

    def __init__(self, domain_id: int, batched: tuple[str, ...] = ()) -> None:
        from rclpy.signals import SignalHandlerOptions

        from ilc_motion.experiment import TOPIC_PRODUCERS
        from ilc_motion.executor_thread import ExecutorThread, make_executor
        from ilc_motion.recorder import BagRecorder
        from ilc_motion_common.graph_auth import GraphKey
        self.key = GraphKey(KEY_BYTES)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.recorder = BagRecorder(context=self.context, batched=batched,
                                    graph_key=self.key, producers=TOPIC_PRODUCERS)
        self.nodes = {name: rclpy.create_node(name, context=self.context)
                      for name in ('slider_sim', 'pd_controller', 'ilc_learner', 'intruder')}
        self.executor = make_executor(self.context)
        for node in (self.recorder, *self.nodes.values()):
            self.executor.add_node(node)
        self.spinner = ExecutorThread(self.executor).start()

    def publisher(self, node: str, topic: str) -> Any:
        """A publisher of ``node`` on ``topic`` with the QoS the graph's writer uses
        (states and commands: the stream writers'; the feed-forward: latched).
        """
        from ilc_interfaces.msg import Feedforward
        from sensor_msgs.msg import JointState

        from ilc_motion_common import qos, topics
        if topic == topics.FEEDFORWARD:
            return self.nodes[node].create_publisher(Feedforward, topic, qos.LATCHED)
        return self.nodes[node].create_publisher(JointState, topic, qos.SAMPLE_WRITER)

    def close(self) -> None:
        self.spinner.stop()
        for node in (*self.nodes.values(), self.recorder):
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_untagged_messages_stay_out_of_the_bags_and_the_latched_replay(domain_id: int,
                                                                        tmp_path: Path):
    """Separate processes' topics: an intruder with the stream writers' QoS sends, in
    the middle of trial 3, an untagged state 3 naming the trial (frame_id "3", 1 m), a
    state with a forged tag, a command copied from the controller's with another
    current; and a well-formed feed-forward of trial 4 without the tag, after the
    learner's Δu_4. The bag holds exactly the graph's states and commands, the next
    bag starts with the learner's Δu_4 (not the intruder's), and the refusals are
    counted and name the intruder.
    """
    from ilc_motion import bags
    from ilc_motion.launcher import wait_until
    from ilc_motion_common import joint_state_cdr, topics
    from ilc_motion_common.messages import feedforward_message

    graph = _Graph(domain_id)
    rec = graph.recorder
    try:
        state_pub = graph.publisher('slider_sim', topics.SLIDER_STATE)
        command_pub = graph.publisher('pd_controller', topics.SLIDER_COMMAND)
        ff_pub = graph.publisher('ilc_learner', topics.FEEDFORWARD)
        forged_state, forged_command, forged_ff = (
            graph.publisher('intruder', topic)
            for topic in (topics.SLIDER_STATE, topics.SLIDER_COMMAND, topics.FEEDFORWARD))
        wait_until(lambda: rec.matched_publishers(topics.SLIDER_STATE) == 2
                   and rec.matched_publishers(topics.SLIDER_COMMAND) == 2
                   and rec.matched_publishers(topics.FEEDFORWARD) == 2, 10.0,
                   what='the recorder matched every publisher')
        # rmw_fastrtps names an endpoint's node from ros_discovery_info, which can lag
        wait_until(lambda: 'intruder' in {i.node_name for i in rec.get_publishers_info_by_topic(
            '/slider/state')}, 10.0, what="the intruder's name in the graph")

        rec.start_bag(tmp_path / 'trial_0003', trial=TRIAL)
        sent_states, sent_commands = [], []
        for n in range(N + 1):
            sent_states.append(_state(graph.key, TRIAL, n, 0.001 * n))
            state_pub.publish(sent_states[-1])
            if n < N:
                sent_commands.append(_command(graph.key, TRIAL, n, 0.01 * n))
                command_pub.publish(sent_commands[-1])
            if n == N // 2:
                forged_state.publish(_state(graph.key, TRIAL, 5, 1.0, tagged=False))
                tag = joint_state_cdr.decode(sent_states[5]).frame_id
                forged_state.publish(joint_state_cdr.encode(0, 5 * DT_NS, tag, ['slider'],
                                                            [1.0], [0.0], [0.5]))
                tag = joint_state_cdr.decode(sent_commands[7]).frame_id
                forged_command.publish(joint_state_cdr.encode(0, 7 * DT_NS, tag,
                                                              ['slider_motor'], [], [],
                                                              [1e3]))
        genuine_ff = feedforward_message(TRIAL + 1, np.full(N, 0.25), key=graph.key)
        ff_pub.publish(genuine_ff)
        wait_until(lambda: rec.bag_count(topics.FEEDFORWARD) == 1, 10.0,
                   what="the learner's feed-forward in the bag")
        forged_ff.publish(feedforward_message(TRIAL + 1, np.full(N, 1e6)))
        wait_until(lambda: rec.unauthenticated['/slider/state'] == 2
                   and rec.unauthenticated['/slider/command'] == 1
                   and rec.unauthenticated['/ilc/feedforward'] == 1
                   and rec.bag_on_grid(topics.SLIDER_STATE, DT_NS, N + 1) == N + 1
                   and rec.bag_on_grid(topics.SLIDER_COMMAND, DT_NS, N) == N, 10.0,
                   what='every message taken')
        summary = rec.close_bag()
        rec.start_bag(tmp_path / 'trial_0004', trial=TRIAL + 1)
        following = rec.close_bag()
    finally:
        graph.close()

    assert not summary.errors
    assert summary.unauthenticated == {'/slider/state': 2, '/slider/command': 1,
                                       '/ilc/feedforward': 1}
    for topic, producer in (('/slider/state', 'slider_sim'),
                            ('/slider/command', 'pd_controller'),
                            ('/ilc/feedforward', 'ilc_learner')):
        assert summary.refused_from[topic].startswith(
            f'publishers of {topic.lstrip("/")} other than {producer}: intruder (gid '), \
            summary.refused_from
    opened = bags.open_bag(tmp_path / 'trial_0003')
    assert [bytes(d) for _, d in opened.raw(bags.SLIDER_STATE)] == sent_states
    assert [bytes(d) for _, d in opened.raw(bags.SLIDER_COMMAND)] == sent_commands
    assert summary.duplicate_stamps == {'/slider/state': 0, '/slider/command': 0}
    assert following.unauthenticated == {} and following.count(topics.FEEDFORWARD) == 1
    ff = bags.read_feedforward(tmp_path / 'trial_0004')
    assert list(ff) == [TRIAL + 1]
    np.testing.assert_array_equal(ff[TRIAL + 1], np.full((1, N), 0.25))


def test_composed_mode_keeps_untagged_samples_of_a_forged_batch_out(domain_id: int,
                                                                     tmp_path: Path):
    """Composed mode: a well-formed SampleBatch from an intruder holding an untagged
    state of the bag's trial on the grid (the batch passes every structural check) and
    a state with a forged tag: both kept out, counted under /slider/state and blamed on
    the publishers of recorder/samples other than record_tap; the tapped samples of the
    graph are all recorded.
    """
    from ilc_interfaces.msg import SampleBatch

    from ilc_composition.record_tap import RecordTap
    from ilc_motion import bags
    from ilc_motion.composed import batched_topics
    from ilc_motion.launcher import wait_until
    from ilc_motion_common import joint_state_cdr, qos, topics

    graph = _Graph(domain_id, batched=batched_topics(True))
    rec, nodes = graph.recorder, graph.nodes
    tap = RecordTap(context=graph.context)
    graph.executor.add_node(tap)
    try:
        tapped_state = tap.tap(graph.publisher('slider_sim', topics.SLIDER_STATE))
        tapped_command = tap.tap(graph.publisher('pd_controller', topics.SLIDER_COMMAND))
        foreign = nodes['intruder'].create_publisher(SampleBatch, topics.RECORDED_SAMPLES,
                                                     qos.SAMPLE_BATCH)
        wait_until(lambda: rec.matched_publishers(topics.SLIDER_STATE) == 2, 10.0,
                   what='the recorder matched both batch publishers')
        wait_until(lambda: 'intruder' in {i.node_name for i in rec.get_publishers_info_by_topic(
            '/recorder/samples')}, 10.0, what="the intruder's name in the graph")
        rec.start_bag(tmp_path / 'trial_0003', trial=TRIAL)
        sent = []
        for n in range(N + 1):
            sent.append(_state(graph.key, TRIAL, n, 0.001 * n))
            tapped_state.publish(sent[-1])
            if n < N:
                tapped_command.publish(_command(graph.key, TRIAL, n, 0.01 * n))
            if n == N // 2:
                untagged = _state(graph.key, TRIAL, 5, 1.0, tagged=False)
                tag = joint_state_cdr.decode(sent[5]).frame_id
                copied = joint_state_cdr.encode(0, 5 * DT_NS, tag, ['slider'], [1.0], [0.0],
                                                [0.5])
                foreign.publish(SampleBatch(
                    topics=['/slider/state'], topic_index=[0, 0], stamp_ns=[7, 8],
                    size=[len(untagged), len(copied)], data=list(untagged + copied)))
        wait_until(lambda: rec.unauthenticated['/slider/state'] == 2
                   and rec.bag_on_grid(topics.SLIDER_STATE, DT_NS, N + 1) == N + 1
                   and rec.bag_on_grid(topics.SLIDER_COMMAND, DT_NS, N) == N, 10.0,
                   what='every sample taken')
        summary = rec.close_bag()
    finally:
        tap.destroy_node()
        graph.close()

    assert not summary.errors and not summary.refused_batches
    assert summary.unauthenticated == {'/slider/state': 2}
    assert summary.refused_from['/slider/state'].startswith(
        'publishers of recorder/samples other than record_tap: intruder (gid ')
    opened = bags.open_bag(tmp_path / 'trial_0003')
    assert [bytes(d) for _, d in opened.raw(bags.SLIDER_STATE)] == sent
    assert summary.count(topics.SLIDER_COMMAND) == N
