"""The fast bag reading (one pass per bag, JointStates decoded in bulk) gives what the
plain one-message-at-a-time deserialization gives, and the report is unchanged.

``data/report_golden/`` holds the report of ``test_report._make_run`` as the report
builder wrote it before the fast reading (report.md with the run folder as ``{RUN}``,
and the SHA-256 of each PNG; matplotlib is pinned in constraints.txt). A deliberate
change of the report's content regenerates it:
``scripts/ros_env.sh python ros_ws/src/ilc_motion/test/test_bag_reading.py --regenerate``.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('matplotlib')

from ilc_motion import bag_store, bags, report  # noqa: E402
from ilc_motion.synthetic import write_trial_bag  # noqa: E402
from ilc_motion_common import joint_state_cdr  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / 'data' / 'report_golden'
STATE = bags.SLIDER_STATE


def _plain_states(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Oracle: every state deserialized alone (rosbags), first of each stamp kept,
    sorted by stamp: stamps [ns], receive times [ns], rows (y, v, F), duplicates.
    """
    from rosbags.highlevel import AnyReader
    seen: dict[int, tuple[int, list[float]]] = {}
    dup = 0
    with AnyReader([path], default_typestore=bag_store.jazzy_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == STATE]
        for conn, recv, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if stamp in seen:
                dup += 1
                continue
            seen[stamp] = (recv, [float(a[0]) if len(a) else np.nan
                                  for a in (msg.position, msg.velocity, msg.effort)])
    stamps = sorted(seen)
    return (np.array(stamps, dtype=np.int64), np.array([seen[s][0] for s in stamps]),
            np.array([seen[s][1] for s in stamps]), dup)


def _odd_state_bag(path: Path) -> None:
    """JointStates of one joint in many layouts: frame ids and names of other lengths,
    empty arrays, negative and large stamps, repeated and unsorted stamps, plus one
    big-endian message (decoded by the deserializer).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = bag_store.jazzy_typestore()
    T = ts.types
    f = np.float64

    def state(ns: int, frame: str, names: list[str], p: list[float], v: list[float],
              e: list[float]) -> object:
        sec, nsec = divmod(ns, 1_000_000_000)
        return T['sensor_msgs/msg/JointState'](
            header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id=frame),
            name=names, position=np.array(p, f), velocity=np.array(v, f), effort=np.array(e, f))

    rng = np.random.default_rng(3)
    msgs = []
    for n in range(400):
        kind = n % 7
        p, v, e = rng.standard_normal(3).tolist()
        if kind == 0:
            msgs.append(state(n * 1_000_000, '', ['slider'], [p], [v], [e]))
        elif kind == 1:
            msgs.append(state(n * 1_000_000, 'base_link', ['slider_x'], [p], [v], [e]))
        elif kind == 2:
            msgs.append(state(n * 1_000_000, 'ab', ['s'], [], [v], []))
        elif kind == 3:
            msgs.append(state(n * 1_000_000 + 7, '', ['x' * (n % 5 + 1)], [p], [], [e]))
        elif kind == 4:
            msgs.append(state((n - 3) * 1_000_000, '', ['slider'], [p], [v], [e]))  # repeat
        elif kind == 5:
            msgs.append(state(-5 * 1_000_000_000 + n, 'f', ['slider'], [p], [v], [e]))
        else:
            msgs.append(state(2**31 * 1_000_000_000 - n - 1, '', ['s'], [p], [v], [e]))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(STATE, 'sensor_msgs/msg/JointState', typestore=ts)
        for i, msg in enumerate(msgs):
            writer.write(conn, 1_000 + i, bytes(ts.serialize_cdr(msg, msg.__msgtype__)))
        writer.write(conn, 10_000, bytes(ts.serialize_cdr(
            msgs[0], msgs[0].__msgtype__, little_endian=False)))


def test_bulk_joint_state_decoding_matches_the_deserializer(tmp_path: Path) -> None:
    bag = tmp_path / 'odd'
    _odd_state_bag(bag)
    stamps, recv, rows, dup = _plain_states(bag)
    assert dup > 50 and np.isnan(rows).any()  # the bag exercises both
    got = bags.read_states(bag)
    np.testing.assert_array_equal(got.stamp_ns, stamps)
    np.testing.assert_array_equal(got.receive_ns, recv)
    np.testing.assert_array_equal(np.column_stack([got.y[0], got.v[0], got.effort[0]]), rows)
    assert got.names == ('slider',)
    assert got.duplicates == dup
    opened = bags.open_bag(bag)
    assert bags.read_states(opened).duplicates == dup
    assert bags.topic_counts(opened) == {STATE: 401}


def test_truncated_joint_state_is_an_error(tmp_path: Path) -> None:
    """A message shorter than its counts say is not decoded from garbage: the
    deserializer sees it and raises.
    """
    ts = bag_store.jazzy_typestore()
    msg = ts.types['sensor_msgs/msg/JointState'](
        header=ts.types['std_msgs/msg/Header'](
            stamp=ts.types['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id=''),
        name=['slider'], position=np.array([1.5]), velocity=np.array([2.5]),
        effort=np.array([3.5]))
    data = bytes(ts.serialize_cdr(msg, msg.__msgtype__))
    raws = [data, data[:-8]]
    with pytest.raises(ValueError):
        joint_state_cdr.layout(data[:-8])
    fake = bags.Bag(tmp_path, {}, {STATE: 'sensor_msgs/msg/JointState'}, {},
                    lambda raw, typ: ts.deserialize_cdr(raw, typ))
    from rosbags.serde import SerdeError
    with pytest.raises(SerdeError):
        bags._decode_joint_states(fake, STATE, raws)
    stamps, rows, names = bags._decode_joint_states(fake, STATE, raws[:1])
    assert stamps.tolist() == [1_000_000_002] and rows.tolist() == [[[1.5], [2.5], [3.5]]]
    assert names == ('slider',)


def _joint_state_bytes(ts, ns: int, names: list[str], p: list[float], v: list[float],
                       e: list[float]) -> bytes:
    T = ts.types
    sec, nsec = divmod(ns, 1_000_000_000)
    msg = T['sensor_msgs/msg/JointState'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=''),
        name=names, position=np.array(p, float), velocity=np.array(v, float),
        effort=np.array(e, float))
    return bytes(ts.serialize_cdr(msg, msg.__msgtype__))


def test_joint_states_of_two_joints_decode_per_joint(tmp_path: Path) -> None:
    ts = bag_store.jazzy_typestore()
    fake = bags.Bag(tmp_path, {}, {STATE: 'sensor_msgs/msg/JointState'}, {},
                    lambda raw, typ: ts.deserialize_cdr(raw, typ))
    names = ['gantry_x', 'gantry_y']
    raws = [_joint_state_bytes(ts, n * 1_000_000, names, [n, -n], [0.5 * n, 2.0], [1.0, n])
            for n in range(5)]
    raws.append(_joint_state_bytes(ts, 5_000_000, names, [5.0, -5.0], [], [1.0, 5.0]))
    stamps, values, got_names = bags._decode_joint_states(fake, STATE, raws)
    assert got_names == tuple(names)
    assert values.shape == (6, 3, 2)
    np.testing.assert_array_equal(values[:, 0, 0], np.arange(6.0))
    np.testing.assert_array_equal(values[:, 0, 1], -np.arange(6.0))
    np.testing.assert_array_equal(values[:5, 1, 1], 2.0)
    assert np.isnan(values[5, 1]).all()       # an empty velocity array: NaN per joint
    # one value short for two joints: an error naming the joints, not garbage
    bad = raws + [_joint_state_bytes(ts, 6_000_000, names, [1.0], [1.0, 1.0], [1.0, 1.0])]
    with pytest.raises(bags.BagError, match='1 values for 2 joints'):
        bags._decode_joint_states(fake, STATE, bad)


def test_reference_and_trial_bag_readers_match_the_deserializer(tmp_path: Path) -> None:
    n, dt = 200, 0.01
    t = np.arange(n) * dt
    r = 0.1 * np.sin(t)
    path = tmp_path / 'trial_0000'
    write_trial_bag(path, 0, r, r - 1e-3 * np.cos(t), dt, delta_u=np.zeros(n),
                    next_delta_u=np.ones(n))
    from rosbags.highlevel import AnyReader
    with AnyReader([path], default_typestore=bag_store.jazzy_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == bags.REFERENCE]
        (conn, _, raw), = list(reader.messages(connections=conns))
        pts = reader.deserialize(raw, conn.msgtype).points
    for _ in range(2):  # the second read comes from the cache: equal, and a copy
        ref = bags.read_reference(path)
        assert ref.position.shape == (1, n) and ref.joint_names == ('slider',)
        np.testing.assert_array_equal(ref.position[0], [p.positions[0] for p in pts])
        np.testing.assert_array_equal(ref.velocity[0], [p.velocities[0] for p in pts])
        np.testing.assert_array_equal(ref.acceleration[0], [p.accelerations[0] for p in pts])
        ref.position[:] = np.nan
    one = bags.open_bag(path)
    err = bags.error_from_bag(one)
    np.testing.assert_array_equal(err.e, bags.error_from_bag(path).e)
    np.testing.assert_allclose(err.e[0], 1e-3 * np.cos(t), rtol=0, atol=1e-15)
    assert bags.read_trial_data(one)[0] == 0 and bags.read_trial_start(one) == [0]
    assert sorted(bags.read_feedforward(one)) == [0, 1]


def test_a_runs_schemas_are_parsed_once_and_checked_against_their_hashes(
        tmp_path: Path) -> None:
    """Bags with the same embedded schemas share one typestore (parsed once); a schema
    that does not give the RIHS01 hash stored beside it is refused, as AnyReader does.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    n, dt = 50, 0.01
    r = np.linspace(0.0, 0.1, n)
    paths = [tmp_path / f'trial_{k:04d}' for k in range(2)]
    for k, path in enumerate(paths):
        write_trial_bag(path, k, r, r - 1e-3, dt, delta_u=np.zeros(n))
    stores = []
    for path in paths:
        with Reader(path) as reader:
            stores.append(bag_store.bag_typestore(reader.connections))
    assert stores[0] is stores[1]
    np.testing.assert_allclose(bags.error_from_bag(paths[1]).e, np.full((1, n), 1e-3), atol=1e-15)

    ts = bag_store.jazzy_typestore()
    bad = tmp_path / 'bad_hash'
    with Writer(bad, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        msgdef, _ = ts.generate_msgdef('sensor_msgs/msg/JointState')
        writer.add_connection(STATE, 'sensor_msgs/msg/JointState', msgdef=msgdef,
                              rihs01=ts.hash_rihs01('std_msgs/msg/Header'))
    with pytest.raises(bags.BagError, match='JointState.*schema hashes to'):
        bags.open_bag(bad)
    with pytest.raises(AnyReaderError, match='hash mismatch'):  # the oracle agrees
        with AnyReader([bad]):
            pass


def _golden_run(tmp_path: Path) -> tuple[str, dict[str, str]]:
    from test_report import _make_run   # this folder is on sys.path (rootdir-less import)
    run = tmp_path / 'run'
    _make_run(run)
    out = tmp_path / 'out'
    md = report.build_report(run, out).read_text().replace(str(run), '{RUN}')
    return md, {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(out.glob('*.png'))}


def test_report_is_unchanged(tmp_path: Path) -> None:
    md, digests = _golden_run(tmp_path)
    assert md == (GOLDEN / 'report.md').read_text()
    assert digests == json.loads((GOLDEN / 'png_sha256.json').read_text())


if __name__ == '__main__' and sys.argv[1:] == ['--regenerate']:
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        md, digests = _golden_run(Path(tmp))
    (GOLDEN / 'report.md').write_text(md)
    (GOLDEN / 'png_sha256.json').write_text(json.dumps(digests, indent=2) + '\n')
    print(f'regenerated {GOLDEN}')
