"""The typed messages of ros_ws/src/ilc_interfaces, built from the PyPI wheels.

- rclpy publishes each message in one process and receives it in another (the test
  process), in the test's leased ROS domain, with every field intact.
- An MCAP bag written with rosbags' Writer (CDR bytes from rclpy, as the recorder
  writes them; schemas from ilc_motion.interfaces) is read back by readers that know
  nothing of this project: a rosbags typestore built only from the bag's embedded
  ``ros2msg`` schemas, and mcap + mcap-ros2-support's decoder. The embedded schemas
  hash (RIHS01) to the hashes rosidl generated for the package.
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip('rclpy')
# no skip without the package: make test builds it, so a missing one is a failure
import ilc_interfaces.msg  # noqa: E402,F401

from interfaces_samples import NAMES, assert_same, samples, topic  # noqa: E402

HERE = Path(__file__).resolve().parent
TIMEOUT_S = 30.0


def test_each_message_crosses_between_two_processes(domain_id: int, ros_node: Any) -> None:
    from ilc_motion.launcher import ros_environment
    from ilc_motion_common import qos

    expected = samples()
    received: dict[str, Any] = {}
    all_here = threading.Event()

    def keep(name: str):
        def callback(msg: Any) -> None:
            received.setdefault(name, msg)
            if len(received) == len(NAMES):
                all_here.set()
        return callback

    for name in NAMES:
        ros_node.create_subscription(type(expected[name]), topic(name), keep(name), qos.LATCHED)
    publisher = subprocess.Popen([sys.executable, str(HERE / 'interfaces_publisher.py')],
                                 env=ros_environment(domain_id), stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert all_here.wait(TIMEOUT_S), (
            f'received only {sorted(received)} of {NAMES} within {TIMEOUT_S} s; publisher: '
            f'{publisher.poll()=}')
    finally:
        out, err = publisher.communicate(input='', timeout=TIMEOUT_S)
    assert publisher.returncode == 0, err
    assert out.strip() == 'ready', (out, err)
    for name in NAMES:
        assert type(received[name]) is type(expected[name])
        assert_same(expected[name], received[name], name)


def _write_bag(path: Path, messages: dict[str, Any]) -> None:
    """One connection per message type, written as the recorder writes: rclpy's CDR
    bytes, rosbags Writer (rosbag2 version 9, MCAP), the topic's QoS in metadata.
    """
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ilc_motion.interfaces import typestore
    from ilc_motion.bag_writer import bag_qos
    from ilc_motion_common import qos

    store = typestore()
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        for i, name in enumerate(NAMES):
            connection = writer.add_connection(
                '/' + topic(name), f'ilc_interfaces/msg/{name}', typestore=store,
                offered_qos_profiles=[bag_qos(qos.LATCHED)])
            writer.write(connection, 1_000_000_000 + i, serialize_message(messages[name]))
    finally:
        writer.close()


def _rosidl_hash(name: str) -> str:
    """The RIHS01 type hash rosidl generated for ilc_interfaces/msg/<name>."""
    from ilc_motion.interfaces import msg_dir
    description = json.loads((msg_dir() / f'{name}.json').read_text())
    return next(h['hash_string'] for h in description['type_hashes']
                if h['type_name'] == f'ilc_interfaces/msg/{name}')


def test_bag_opens_with_only_its_own_schemas(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    expected = samples()
    bag = tmp_path / 'bag'
    _write_bag(bag, expected)

    # rosbags: an EMPTY typestore, fed only from the definitions the bag embeds
    with Reader(bag) as reader:
        store = get_typestore(Stores.EMPTY)
        for connection in reader.connections:
            assert connection.msgdef.data, f'{connection.topic}: no embedded definition'
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        decoded = {}
        for connection, _, raw in reader.messages():
            name = connection.msgtype.rsplit('/', 1)[1]
            decoded[name] = store.deserialize_cdr(raw, connection.msgtype)
            assert connection.digest == _rosidl_hash(name), name
            assert store.hash_rihs01(connection.msgtype) == _rosidl_hash(name), name
    assert sorted(decoded) == sorted(NAMES)
    for name in NAMES:
        assert_same(expected[name], decoded[name], f'rosbags {name}')

    # mcap + mcap-ros2-support: the MCAP file's own ros2msg schemas
    [mcap_file] = bag.glob('*.mcap')
    seen = []
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg'
            name = schema.name.rsplit('/', 1)[1]
            assert channel.topic == '/' + topic(name)
            assert_same(expected[name], msg, f'mcap {name}')
            seen.append(name)
    assert seen == list(NAMES)
