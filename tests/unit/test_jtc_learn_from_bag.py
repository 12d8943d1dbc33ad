"""scripts/learn_from_bag.py on bags written here: /joint_states from the JTC
stand-in (slider_sim.jtc, pure simulation, 0.6 s trial) plus the commanded
JointTrajectory; the next feed-forward must equal the learning law's, and bad
bags are refused with a clear message.
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip('rclpy')   # the bag writer (ilc_motion.recorder) imports rclpy
pytest.importorskip('rosbags')

# imports after the skips: their modules need rclpy / rosbags
from ilc_controller.ilc import ILCSettings  # noqa: E402
from ilc_controller.jtc_trial import JTCLearning, trial_command, trial_signals  # noqa: E402
from ilc_controller.resample import resample_joint_states  # noqa: E402
from ilc_motion.jtc_bags import (Trajectory, read_trajectories,  # noqa: E402
                                 trajectory_from_yaml)
from ilc_motion_common import jtc_topics  # noqa: E402
from slider_sim.jtc import JTCGains, JTCStandIn, SampledTrajectory  # noqa: E402
from slider_sim.plant import LinearFrictionPlant, SliderSimulation  # noqa: E402
from trajectory_server.profiles import printer_profile  # noqa: E402

MS = 1_000_000
START = 1_700_000_000 * 1_000_000_000 + 123_456_789   # an arbitrary wall-clock start [ns]
TOPIC = '/' + jtc_topics.trajectory_topic()


def run_trial(delta_u: np.ndarray | None = None):
    ref = printer_profile(dt=0.001, duration_s=0.6, move_time_s=0.2, dwell_s=0.1)
    du = np.zeros(ref.n) if delta_u is None else delta_u
    cmd = trial_command(['slider'], ref.dt, ref.position, ref.velocity, ref.acceleration, du,
                        release_s=0.2)
    tfs = np.round(cmd.time_s * 1e9).astype(np.int64)
    jtc = JTCStandIn(SliderSimulation(LinearFrictionPlant.rigid(), ref.dt, 10), ['slider'],
                     [JTCGains(jtc_topics.DEFAULT_GAIN_P_N_PER_M,
                               jtc_topics.DEFAULT_GAIN_D_NS_PER_M)], 5.7)
    jtc.set_trajectory(SampledTrajectory(tfs, cmd.positions, cmd.velocities,
                                         cmd.accelerations, cmd.effort, start_ns=START))
    t0 = START - 20 * MS + 300_000             # the driver's own grid, 0.3 ms off the start
    states = []
    for n in range(ref.n + 60):
        t = t0 + n * MS
        y, v, _ = jtc.update(n, t)
        states.append((t, y, v))
    traj = Trajectory(START, START - 500 * MS, ('slider',), tfs, cmd.positions, cmd.velocities,
                      cmd.accelerations, cmd.effort)
    return ref, traj, states


def write_bag(path: Path, traj: Trajectory | None, states, names=('slider',)) -> Path:
    from rclpy.qos import QoSProfile
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.jtc_bags import write_trajectory_bag
    from ilc_motion.recorder import TopicSpec, _OpenBag
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    if traj is not None:   # the trajectory in its own bag first, then merged by topic
        write_trajectory_bag(path, TOPIC, traj, stamp_ns=traj.receive_ns)
        return path
    spec = TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', QoSProfile(depth=10))
    bag = _OpenBag(path, [(spec, '/joint_states')])
    for i, (t, y, v) in enumerate(states):   # received in list order, 0.2 ms after
        msg = T['sensor_msgs/msg/JointState'](
            header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=t // 10**9, nanosec=t % 10**9),
                frame_id=''),
            name=list(names), position=np.array([y]), velocity=np.array([v]),
            effort=np.array([0.0]))
        recv = states[0][0] + i * MS + 200_000
        bag.write('/joint_states', recv, bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState')))
    bag.close()
    return path


def trial_bag(tmp_path: Path, traj, states, names=('slider',)) -> Path:
    """A bag holding both topics (the recorder writes one bag per trial likewise)."""
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.recorder import TopicSpec, _OpenBag
    parts = [write_bag(tmp_path / 'part_traj', traj, None),
             write_bag(tmp_path / 'part_js', None, states, names)]
    out = tmp_path / 'trial'
    specs = [(TopicSpec(TOPIC, 'trajectory_msgs/msg/JointTrajectory', QoSProfile(depth=10)),
              TOPIC),
             (TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', QoSProfile(depth=10)),
              '/joint_states')]
    bag = _OpenBag(out, specs)
    with AnyReader(parts, default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, stamp, raw in reader.messages():
            bag.write(conn.topic, stamp, bytes(raw))
    bag.close()
    return out


@pytest.fixture(scope='module')
def learn_from_bag(load_script) -> ModuleType:
    """scripts/learn_from_bag.py, the command under test."""
    return load_script('learn_from_bag')


def test_next_feedforward_equals_the_learning_law(learn_from_bag: ModuleType, tmp_path: Path,
                                                  capsys) -> None:
    ref, traj, states = run_trial()
    bag = trial_bag(tmp_path, traj, states)
    out = tmp_path / 'next'
    assert learn_from_bag.main([str(bag), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'max|e|' in printed and 'next.yaml' in printed
    # Expected: the law on the resampled states (jtc_learner's defaults).
    d = learn_from_bag._defaults()
    t = np.array([s[0] for s in states])
    res = resample_joint_states((t - START) * 1e-9, ['slider'], np.array([s[1] for s in states]),
                                np.array([s[2] for s in states]), np.arange(ref.n) * ref.dt,
                                ['slider'])
    sig = trial_signals(ref.position, ref.velocity, res, np.zeros(ref.n), ref.dt)
    learning = JTCLearning(ILCSettings(d['kp'], d['kd_s'], d['lead_samples'],
                                       d['learning_signal'], d['q_cutoff_hz'], d['q_order']),
                           ref.dt, d['jtc_p'], d['jtc_d'])
    expected, metrics = learning.update(np.zeros(ref.n), sig)
    assert 1e-3 < metrics.max_abs_error_m < 1e-2      # PD alone moved and lagged
    nxt = trajectory_from_yaml(out.with_suffix('.yaml'))
    assert nxt.start_ns == 0 and nxt.names == ('slider',)
    assert nxt.tfs_ns.size == ref.n + 1                # + the release point
    np.testing.assert_allclose(nxt.effort[1:ref.n, 0], expected[:ref.n - 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(nxt.positions[:ref.n, 0], ref.position, atol=0)
    [in_bag] = read_trajectories(out, TOPIC)           # the one-message bag
    np.testing.assert_array_equal(in_bag.effort, nxt.effort)
    # The same with the reference from an ilc-motion bag's /reference topic.
    from ilc_motion.jtc_bags import write_trajectory_bag
    ref_traj = Trajectory(0, 0, ('slider',), traj.tfs_ns[:ref.n], traj.positions[:ref.n],
                          traj.velocities[:ref.n], traj.accelerations[:ref.n], None)
    ref_bag = write_trajectory_bag(tmp_path / 'refbag', '/reference', ref_traj)
    assert learn_from_bag.main([str(bag), '--reference', str(ref_bag),
                                '--out', str(tmp_path / 'next_ref')]) == 0
    np.testing.assert_array_equal(trajectory_from_yaml(tmp_path / 'next_ref.yaml').effort,
                                  nxt.effort)
    capsys.readouterr()
    # Learning again from a trial run with that feed-forward lowers the error.
    ref, traj2, states2 = run_trial(expected)
    (tmp_path / 'second').mkdir()
    bag2 = trial_bag(tmp_path / 'second', traj2, states2)
    assert learn_from_bag.main([str(bag2), '--out', str(tmp_path / 'next2')]) == 0
    assert float(capsys.readouterr().out.split('max|e| ')[1].split(' m')[0]) < \
        0.5 * metrics.max_abs_error_m


def test_bad_bags_are_refused(learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    ref, traj, states = run_trial()
    # no /joint_states
    only_traj = write_bag(tmp_path / 'only_traj', traj, None)
    assert learn_from_bag.main([str(only_traj), '--out', str(tmp_path / 'a')]) == 1
    assert 'no /joint_states message' in capsys.readouterr().err
    # names that do not match
    (tmp_path / 'names').mkdir()
    bag = trial_bag(tmp_path / 'names', traj, states, names=('elbow',))
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'b')]) == 1
    assert "joint names ['elbow'] do not match the reference ['slider']" in \
        capsys.readouterr().err
    # stamps that go back
    swapped = list(states)
    swapped[100], swapped[101] = swapped[101], swapped[100]
    (tmp_path / 'back').mkdir()
    bag = trial_bag(tmp_path / 'back', traj, swapped)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'c')]) == 1
    assert 'stamps are not monotonic' in capsys.readouterr().err
    # a trajectory with fewer points than the reference
    short = Trajectory(traj.start_ns, traj.receive_ns, traj.names, traj.tfs_ns[:300],
                       traj.positions[:300], traj.velocities[:300], traj.accelerations[:300],
                       traj.effort[:300])
    (tmp_path / 'short').mkdir()
    bag = trial_bag(tmp_path / 'short', short, states)
    ref_yaml = tmp_path / 'ref.yaml'
    from ilc_motion.jtc_bags import trajectory_to_yaml
    ref_yaml.write_text(trajectory_to_yaml(traj))
    assert learn_from_bag.main([str(bag), '--reference', str(ref_yaml),
                                '--out', str(tmp_path / 'd')]) == 1
    assert 'fewer than the reference' in capsys.readouterr().err
    for name in 'abcd':
        assert not (tmp_path / name).exists() and not (tmp_path / f'{name}.yaml').exists()
