"""BagRecorder with small publishers of our own: counts, latched replay, read-back."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')


@pytest.fixture
def recorder_graph(domain_id: int):
    """(recorder, publisher node) in one private context, spun by an executor thread."""
    from rclpy.signals import SignalHandlerOptions

    from ilc_motion.executor_thread import ExecutorThread, make_executor
    from ilc_motion.recorder import BagRecorder
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    recorder = BagRecorder(context=context)
    pub_node = rclpy.create_node('fake_graph', context=context)
    executor = make_executor(context)
    executor.add_node(recorder)
    executor.add_node(pub_node)
    spinner = ExecutorThread(executor).start()
    try:
        yield recorder, pub_node
    finally:
        spinner.stop()
        recorder.destroy_node()
        pub_node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_recorder_counts_replays_latched_and_reads_back(recorder_graph, tmp_path: Path):
    from ilc_interfaces.msg import TrialStart
    from sensor_msgs.msg import JointState

    from ilc_motion_common.graph_guard import trial_start_msg

    from ilc_motion import bags
    from ilc_motion.launcher import wait_until
    from ilc_motion_common import qos, topics
    from ilc_motion_common.array_codec import PHASE_LFFC, PHASE_PD
    from ilc_motion_common.messages import feedforward_message, trial_data_message
    from ilc_motion_common.reference_msg import reference_to_msg

    recorder, node = recorder_graph
    n_samples, dt = 50, 1e-3
    pubs = {name: node.create_publisher(
        {topics.TRIAL_START: TrialStart, topics.SLIDER_STATE: JointState,
         topics.SLIDER_COMMAND: JointState}.get(name, None) or _latched_type(name), name,
        qos.BY_TOPIC[name]) for name in qos.BY_TOPIC}
    wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 10.0,
               what='recorder subscriptions matched')
    r = np.sin(np.arange(n_samples) * 0.1)
    pubs[topics.REFERENCE].publish(reference_to_msg(dt, r, np.zeros_like(r), np.zeros_like(r)))
    pubs[topics.FEEDFORWARD].publish(feedforward_message(0, np.zeros(n_samples)))
    wait_until(lambda: recorder.received(topics.FEEDFORWARD) == 1
               and recorder.received(topics.REFERENCE) == 1, 10.0, what='latched messages')

    phases = (PHASE_PD, PHASE_LFFC)
    for trial in (0, 1):
        bag = tmp_path / f'trial_{trial:04d}'
        if trial:  # a state received while no bag is open belongs to no bag
            before = recorder.received(topics.SLIDER_STATE)
            stray = JointState(name=['slider'], position=[9.0], velocity=[0.0], effort=[0.0])
            stray.header.stamp.sec = 99
            pubs[topics.SLIDER_STATE].publish(stray)
            wait_until(lambda before=before: recorder.received(topics.SLIDER_STATE) > before,
                       5.0)
        recorder.start_bag(bag)
        pubs[topics.TRIAL_START].publish(trial_start_msg(trial, 0, n_samples, phase=phases[trial]))
        y = r - 0.01 * (trial + 1) * np.cos(np.arange(n_samples + 1))[:n_samples]
        for n in range(n_samples + 1):
            state = JointState(name=['slider'], position=[float(y[min(n, n_samples - 1)])],
                               velocity=[0.0], effort=[0.0])
            state.header.stamp.sec, state.header.stamp.nanosec = divmod(n * 1_000_000, 10**9)
            before = recorder.received(topics.SLIDER_STATE)
            pubs[topics.SLIDER_STATE].publish(state)
            wait_until(lambda before=before: recorder.received(topics.SLIDER_STATE) > before,
                       5.0)
            if n < n_samples:
                cmd = JointState(name=['slider_motor'], effort=[0.1 * n])
                cmd.header.stamp = state.header.stamp
                pubs[topics.SLIDER_COMMAND].publish(cmd)
        signals = {s: np.zeros(n_samples) for s in ('t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u')}
        signals['r'], signals['y'] = r, y[:n_samples]
        signals['t'] = np.arange(n_samples) * dt
        pubs[topics.TRIAL_DATA].publish(trial_data_message(trial, signals, phase=phases[trial]))
        pubs[topics.FEEDFORWARD].publish(
            feedforward_message(trial + 1, np.full(n_samples, trial + 1.0)))
        wait_until(lambda: recorder.bag_count(topics.FEEDFORWARD) == 2
                   and recorder.bag_count(topics.SLIDER_COMMAND) == n_samples
                   and recorder.bag_count(topics.TRIAL_DATA) == 1, 10.0, what='bag complete')
        summary = recorder.close_bag()
        assert summary is not None and not summary.errors
        assert summary.count(topics.SLIDER_STATE) == n_samples + 1
        assert summary.distinct_stamps['/slider/state'] == n_samples + 1
        assert summary.count(topics.SLIDER_COMMAND) == n_samples
        assert summary.count(topics.REFERENCE) == 1  # replayed latched reference
        assert (bag / 'metadata.yaml').is_file()

        counts = bags.topic_counts(bag)
        assert counts['/slider/state'] == n_samples + 1
        assert counts['/reference'] == 1 and counts['/ilc/feedforward'] == 2
        assert sorted(bags.read_feedforward(bag)) == [trial, trial + 1]
        assert bags.read_trial_start(bag) == [trial]
        err = bags.error_from_bag(bag)
        np.testing.assert_allclose(err.e[0], r - y[:n_samples], rtol=0, atol=0)
        k, data = bags.read_trial_data(bag)
        assert k == trial and bags.read_trial(bag).phase == phases[trial]
        np.testing.assert_array_equal(data['y'], y[:n_samples])
        _decode_with_the_bags_own_schemas(bag, trial, phases[trial], y[:n_samples], n_samples)
        ref = bags.read_reference(bag)
        assert ref.n == n_samples and ref.dt == pytest.approx(dt)
        assert bags.read_commands(bag).current[0, -1] == pytest.approx(0.1 * (n_samples - 1))
        # receive times: DDS reception times, in order within the bag
        opened = bags.open_bag(bag)
        times = [ts for topic in opened.msgtypes for ts, _ in opened.raw(topic)]
        assert all(t > 1.5e18 for t in times)  # ns since the epoch
        state_times = [ts for ts, _ in opened.raw(bags.SLIDER_STATE)]
        assert state_times == sorted(state_times)


def _latched_type(name: str):
    from ilc_interfaces.msg import Feedforward, LffcParameters, TrialData
    from trajectory_msgs.msg import JointTrajectory

    from ilc_motion_common import topics
    return {topics.REFERENCE: JointTrajectory, topics.TRIAL_DATA: TrialData,
            topics.FEEDFORWARD: Feedforward, topics.LFFC_PARAMETERS: LffcParameters}[name]


def _decode_with_the_bags_own_schemas(bag: Path, trial: int, phase: int, y: np.ndarray,
                                      n: int) -> None:
    """The recorder's bag opens with readers that know only the bag: a rosbags
    typestore fed from nothing but each MCAP channel's ros2msg schema
    (get_types_from_msg on the schema data, nested Signal / LockstepHealth / Header
    included), and mcap-ros2-support's decoder.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    [mcap_file] = bag.glob('*.mcap')
    store = get_typestore(Stores.EMPTY)
    decoded: dict[str, list] = {}
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        for schema in schemas.values():
            assert schema.encoding == 'ros2msg' and schema.data, schema.name
            store.register(get_types_from_msg(schema.data.decode(), schema.name))
        for schema, channel, message in reader.iter_messages():
            decoded.setdefault(channel.topic, []).append(
                store.deserialize_cdr(message.data, schema.name))
    assert {'ilc_interfaces/msg/TrialData', 'ilc_interfaces/msg/Feedforward',
            'ilc_interfaces/msg/TrialStart', 'ilc_interfaces/msg/Signal',
            'ilc_interfaces/msg/LockstepHealth', 'std_msgs/msg/Header'} <= set(store.types)
    (data,) = decoded['/ilc/trial_data']
    assert (data.trial, data.phase, data.samples, data.health.valid) == (trial, phase, n, True)
    signals = {s.name: s for s in data.signals}
    np.testing.assert_array_equal(signals['y'].values, y)
    assert signals['y'].unit == 'm' and signals['u'].unit == 'A'
    assert [m.trial for m in decoded['/ilc/feedforward']] == [trial, trial + 1]
    assert [(m.trial, m.samples, m.phase) for m in decoded['/trial/start']] == [(trial, n, phase)]

    with open(mcap_file, 'rb') as stream:
        seen = {}
        for _, channel, _, msg in make_reader(
                stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(msg)
    (data,) = seen['/ilc/trial_data']
    assert (data.trial, data.phase) == (trial, phase)
    np.testing.assert_array_equal(
        next(s.values for s in data.signals if s.name == 'y'), y)
    assert seen['/trial/start'][0].samples == n


def test_recorder_reports_messages_lost(domain_id: int, tmp_path: Path):
    """A recorder that misses samples says so: its process is stopped (SIGSTOP) while a
    writer with a 10-sample history publishes 2,000 samples, so the writer moves on past
    samples the recorder never got; the bag's summary names the loss (message_lost).
    """
    import json
    import os
    import signal
    import subprocess
    import sys

    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ilc_motion.launcher import wait_until
    topic, published = '/loss_probe/state', 2000
    child = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name('recorder_loss_probe.py')),
         str(domain_id), str(tmp_path / 'bag'), topic],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == 'ready'
        node = rclpy.create_node('loss_writer', context=context)
        pub = node.create_publisher(JointState, topic, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, what='recorder matched')
        os.kill(child.pid, signal.SIGSTOP)
        try:
            for i in range(published):
                msg = JointState()
                msg.header.stamp.nanosec = i * 1000
                msg.position = [float(i)]
                pub.publish(msg)
        finally:
            os.kill(child.pid, signal.SIGCONT)
        out, _ = child.communicate('', timeout=90)  # stdin closed: the probe closes the bag
        summary = json.loads(out.strip().splitlines()[-1])
        assert child.returncode == 0
        assert summary['count'] < published, (
            f'the recorder got all {published} samples: the test did not force a loss')
        assert summary['messages_lost'].get(topic, 0) >= 1, summary
        node.destroy_node()
    finally:
        if child.poll() is None:
            os.kill(child.pid, signal.SIGCONT)
            child.kill()
            child.wait()
        rclpy.try_shutdown(context=context)


def test_composed_mode_records_the_tapped_samples_from_their_batches(domain_id: int,
                                                                     tmp_path: Path):
    """BagRecorder(batched=state, command) with lockstep_host's RecordTap: the bag holds
    exactly the samples published through the tapped publishers (their bytes, logged at
    their publish time), the batch publisher counts as the topics' matched publisher;
    a sample published on slider/state past the tap is not recorded, and foreign
    batches (arrays that disagree; a sample that is no whole JointState) are refused
    whole without spoiling the bag.
    """
    from ilc_interfaces.msg import SampleBatch
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ilc_composition.record_tap import RecordTap
    from ilc_motion import bags
    from ilc_motion.composed import batched_topics
    from ilc_motion.launcher import wait_until
    from ilc_motion.executor_thread import ExecutorThread, make_executor
    from ilc_motion.recorder import BagRecorder
    from ilc_motion_common import joint_state_cdr, qos, topics

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    recorder = BagRecorder(context=context, batched=batched_topics(True))
    tap = RecordTap(context=context)
    host = rclpy.create_node('fake_host', context=context)
    executor = make_executor(context)
    for node in (recorder, tap, host):
        executor.add_node(node)
    spinner = ExecutorThread(executor).start()
    try:
        state_pub = host.create_publisher(JointState, topics.SLIDER_STATE, qos.SAMPLE_WRITER)
        command_pub = host.create_publisher(JointState, topics.SLIDER_COMMAND,
                                            qos.SAMPLE_WRITER)
        foreign = host.create_publisher(SampleBatch, topics.RECORDED_SAMPLES, qos.SAMPLE_BATCH)
        tapped_state, tapped_command = tap.tap(state_pub), tap.tap(command_pub)
        wait_until(lambda: recorder.matched_publishers(topics.SLIDER_STATE) >= 2
                   and recorder.matched_publishers(topics.SLIDER_COMMAND) >= 2, 10.0,
                   what='the recorder matched the batch publishers')
        assert state_pub.get_subscription_count() == 0  # the recorder reads batches only

        n, dt_ns = 300, 1_000_000
        recorder.start_bag(tmp_path / 'trial_0003', trial=3)
        t0 = time.time_ns()
        sent = {}
        for k in range(n + 1):
            sec, nsec = divmod(k * dt_ns, 10**9)
            data = joint_state_cdr.encode(sec, nsec, '3', ['slider'], [0.001 * k], [0.0],
                                          [0.0])
            tapped_state.publish(data)
            sent[k] = data
            if k < n:
                tapped_command.publish(joint_state_cdr.encode(
                    sec, nsec, '3', ['slider_motor'], [], [], [0.01 * k]))
            if k == n // 2:
                state_pub.publish(joint_state_cdr.encode(9, 0, '3', ['slider'], [9.0],
                                                         [0.0], [0.0]))
                foreign.publish(SampleBatch(topics=['/slider/state'], topic_index=[0],
                                            stamp_ns=[1], size=[99], data=[0, 1, 0, 0]))
                foreign.publish(SampleBatch(topics=['/slider/state'], topic_index=[0],
                                            stamp_ns=[5], size=[8],
                                            data=list(b'\x00\x01\x00\x00a\x00\x00\x00')))
        t1 = time.time_ns()
        wait_until(lambda: recorder.bag_on_grid(topics.SLIDER_STATE, dt_ns, n + 1) == n + 1
                   and recorder.bag_on_grid(topics.SLIDER_COMMAND, dt_ns, n) == n, 10.0,
                   what='every tapped sample in the bag')
        wait_until(lambda: tap.batches_sent >= 1, 5.0)
        summary = recorder.close_bag()
    finally:
        spinner.stop()
        for node in (host, tap, recorder):
            node.destroy_node()
        rclpy.try_shutdown(context=context)

    assert not summary.errors
    assert summary.count(topics.SLIDER_STATE) == n + 1
    assert summary.count(topics.SLIDER_COMMAND) == n
    assert summary.duplicate_stamps['/slider/state'] == 0
    assert len(summary.refused_batches) == 2, summary.refused_batches
    assert 'add up to 99 bytes, the data has 4' in summary.refused_batches[0]
    assert 'truncated JointState (8 bytes)' in summary.refused_batches[1]
    opened = bags.open_bag(tmp_path / 'trial_0003')
    raw_states = list(opened.raw(bags.SLIDER_STATE))
    assert [bytes(data) for _, data in raw_states] == [sent[k] for k in range(n + 1)]
    assert all(t0 <= t <= t1 for t, _ in raw_states)  # publish times
    states = bags.read_states(tmp_path / 'trial_0003')
    np.testing.assert_allclose(states.y[0], 0.001 * np.arange(n + 1), rtol=0, atol=0)
    np.testing.assert_allclose(bags.read_commands(tmp_path / 'trial_0003').current[0],
                               0.01 * np.arange(n), rtol=0, atol=1e-15)
