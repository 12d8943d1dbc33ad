"""Bags of a robot with a JointTrajectoryController: /joint_states and the commanded
JointTrajectory (reading with :mod:`ilc_motion.bags`, writing with
:mod:`ilc_motion.bag_writer`), and JointTrajectory <-> YAML.

The YAML is the message as ``ros2 topic pub`` takes it (header, joint_names,
points with positions, velocities, accelerations, effort, time_from_start).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from ilc_motion.bag_store import BagError, messages_of, topic_counts

__all__ = ['JointStateSamples', 'Trajectory', 'read_joint_states', 'read_trajectories',
           'trajectory_to_yaml', 'trajectory_from_yaml', 'write_trajectory_bag',
           'JOINT_TRAJECTORY_TYPE']

JOINT_TRAJECTORY_TYPE = 'trajectory_msgs/msg/JointTrajectory'
_NS = 1_000_000_000


@dataclass(frozen=True)
class JointStateSamples:
    """/joint_states in bag order: stamps [ns] (M), names (J), position and
    velocity (M, J) in ``names`` order.
    """

    stamp_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A JointTrajectory as arrays: start stamp [ns] (0 = "now"), receive time [ns],
    names (J), time_from_start [ns] (M), positions (M, J), velocities,
    accelerations, effort ((M, J) or None when the points carry none).
    """

    start_ns: int
    receive_ns: int
    names: tuple[str, ...]
    tfs_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None
    accelerations: np.ndarray | None
    effort: np.ndarray | None


def _topic(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def read_joint_states(path: Path | str, topic: str = '/joint_states',
                      joint_names: Sequence[str] | None = None) -> JointStateSamples:
    """Every JointState of ``topic``, in bag order, with its values in the order of
    ``joint_names`` (each message may name them in any order: mapped by name), or
    without ``joint_names`` in the first message's order (every message naming
    the same joints in the same order).

    Raises:
        BagError: no such topic, a message whose names are not ``joint_names`` (or
            the first message's), a sample without a position or velocity per joint.
    """
    from ilc_controller.resample import ResampleError, joint_columns
    topic = _topic(topic)
    if topic_counts(path).get(topic, 0) == 0:
        raise BagError(f'{path}: no {topic} message (topics: {sorted(topic_counts(path))})')
    stamps, names, pos, vel = [], [], [], []
    for _, msg in messages_of(path, topic):
        stamps.append(int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec))
        names.append(tuple(msg.name))
        pos.append(msg.position)
        vel.append(msg.velocity)
    want = tuple(joint_names) if joint_names is not None else names[0]
    if joint_names is None:
        other = next((i for i, n in enumerate(names) if n != want), None)
        if other is not None:
            raise BagError(f'{path}: {topic} message {other} names {list(names[other])}, the '
                           f'first named {list(want)}')
    try:
        position, velocity = joint_columns(names, pos, vel, want)
    except ResampleError as exc:
        raise BagError(f'{path}: {topic} {exc}') from None
    return JointStateSamples(np.array(stamps, dtype=np.int64), want, position, velocity)


def _field(points: Any, name: str, j: int) -> np.ndarray | None:
    rows = [np.asarray(getattr(p, name), dtype=float) for p in points]
    if all(r.size == 0 for r in rows):
        return None
    for i, r in enumerate(rows):
        if r.size != j:
            raise BagError(f'point {i} has {r.size} {name} for {j} joints')
    return np.array(rows).reshape(len(rows), j)


def _from_msg(msg: Any, receive_ns: int) -> Trajectory:
    names = tuple(msg.joint_names)
    j = len(names)
    pts = msg.points
    tfs = np.array([int(p.time_from_start.sec) * _NS + int(p.time_from_start.nanosec)
                    for p in pts], dtype=np.int64)
    pos = _field(pts, 'positions', j)
    if pos is None:
        raise BagError('trajectory points carry no positions')
    return Trajectory(int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec),
                      receive_ns, names, tfs, pos, _field(pts, 'velocities', j),
                      _field(pts, 'accelerations', j), _field(pts, 'effort', j))


def read_trajectories(path: Path | str, topic: str) -> list[Trajectory]:
    """Every JointTrajectory of ``topic`` (BagError when there is none)."""
    topic = _topic(topic)
    if topic_counts(path).get(topic, 0) == 0:
        raise BagError(f'{path}: no {topic} message (topics: {sorted(topic_counts(path))})')
    return [_from_msg(msg, recv) for recv, msg in messages_of(path, topic)]


def trajectory_to_yaml(traj: Trajectory) -> str:
    """The message as YAML (``ros2 topic pub <topic> trajectory_msgs/msg/JointTrajectory``)."""
    def rows(a: np.ndarray | None, i: int) -> list[float]:
        return [] if a is None else [float(x) for x in a[i]]
    doc = {
        'header': {'stamp': {'sec': traj.start_ns // _NS, 'nanosec': traj.start_ns % _NS},
                   'frame_id': ''},
        'joint_names': list(traj.names),
        'points': [{'positions': rows(traj.positions, i),
                    'velocities': rows(traj.velocities, i),
                    'accelerations': rows(traj.accelerations, i),
                    'effort': rows(traj.effort, i),
                    'time_from_start': {'sec': int(t) // _NS, 'nanosec': int(t) % _NS}}
                   for i, t in enumerate(traj.tfs_ns.tolist())],
    }
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)


def trajectory_from_yaml(path: Path | str) -> Trajectory:
    """Read a file written by :func:`trajectory_to_yaml`."""
    from types import SimpleNamespace as NS
    doc = yaml.safe_load(Path(path).read_text())
    try:
        points = [NS(positions=p.get('positions', []), velocities=p.get('velocities', []),
                     accelerations=p.get('accelerations', []), effort=p.get('effort', []),
                     time_from_start=NS(**p['time_from_start'])) for p in doc['points']]
        msg = NS(joint_names=doc['joint_names'], points=points,
                 header=NS(stamp=NS(**doc.get('header', {}).get('stamp', {'sec': 0,
                                                                          'nanosec': 0}))))
    except (KeyError, TypeError, AttributeError) as exc:
        raise BagError(f'{path}: not a JointTrajectory YAML ({exc!r})') from None
    return _from_msg(msg, 0)


def write_trajectory_bag(path: Path | str, topic: str, traj: Trajectory,
                         stamp_ns: int = 0) -> Path:
    """A one-message rosbag2 (MCAP) bag holding ``traj`` on ``topic``, written with the
    recorder's writer (replay it with scripts/replay_bag.py).
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.bag_writer import OpenBag
    from ilc_motion.recorder_topics import TopicSpec
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    zero = np.zeros(0)

    def row(a: np.ndarray | None, i: int) -> np.ndarray:
        return zero if a is None else np.asarray(a[i], dtype=np.float64)
    points = [T['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=row(traj.positions, i), velocities=row(traj.velocities, i),
        accelerations=row(traj.accelerations, i), effort=row(traj.effort, i),
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=int(t) // _NS,
                                                              nanosec=int(t) % _NS))
        for i, t in enumerate(traj.tfs_ns.tolist())]
    msg = T[JOINT_TRAJECTORY_TYPE](
        header=T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=traj.start_ns // _NS,
                                                    nanosec=traj.start_ns % _NS),
            frame_id=''),
        joint_names=list(traj.names), points=points)
    topic = _topic(topic)
    spec = TopicSpec(topic, JOINT_TRAJECTORY_TYPE,
                     QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE))
    bag = OpenBag(Path(path), [(spec, topic)])
    bag.write(topic, int(stamp_ns), bytes(ts.serialize_cdr(msg, JOINT_TRAJECTORY_TYPE)))
    bag.close()
    return Path(path)
