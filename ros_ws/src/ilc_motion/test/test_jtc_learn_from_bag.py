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

pytest.importorskip('rclpy')   # the bag writer (ilc_motion.bag_writer) imports rclpy
pytest.importorskip('rosbags')

# imports after the skips: their modules need rclpy / rosbags
from ilc_controller.ilc import ILCSettings  # noqa: E402
from ilc_controller.jtc_trial import JTCLearning, trial_command, trial_signals  # noqa: E402
from ilc_controller.learner import LearnerConfig  # noqa: E402
from ilc_controller.resample import resample_joint_states  # noqa: E402
from ilc_motion.jtc_bags import (Trajectory, read_trajectories,  # noqa: E402
                                 trajectory_from_yaml)
from ilc_motion_common import jtc_topics  # noqa: E402
from slider_sim.jtc import JTCGains, JTCStandIn  # noqa: E402
from slider_sim.jtc_trajectory import SampledTrajectory  # noqa: E402
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation  # noqa: E402
from trajectory_server.profiles import printer_profile  # noqa: E402

MS = 1_000_000
START = 1_700_000_000 * 1_000_000_000 + 123_456_789   # an arbitrary wall-clock start [ns]
TOPIC = '/' + jtc_topics.trajectory_topic()
#: The second joint of the 2-joint runs: a heavier axis on its own gains, moving the
#: reference scaled by -0.5 (each joint's own motion).
Z_SCALE, Z_MASS, Z_P, Z_D = -0.5, 0.9, 2400.0, 50.0
#: The stand-in JTC's gains, given on the command line (learn_from_bag has no default).
G = ['--jtc-p', str(jtc_topics.DEFAULT_GAIN_P_N_PER_M),
     '--jtc-d', str(jtc_topics.DEFAULT_GAIN_D_NS_PER_M)]


def reference_rows(names=('slider',)):
    """Dt [s] and (n_joints, N) r, ṙ, r̈ of a 0.6 s printer move (joint 2: scaled)."""
    ref = printer_profile(dt=0.001, duration_s=0.6, move_time_s=0.2, dwell_s=0.1)
    scale = np.array([1.0, Z_SCALE][:len(names)])[:, None]
    return ref.dt, scale * ref.position, scale * ref.velocity, scale * ref.acceleration


def run_trial(delta_u: np.ndarray | None = None, names=('slider',)):
    """One trial through the pure stand-in: the reference, the commanded
    Trajectory and the joint states [(stamp ns, positions, velocities)].
    """
    dt, r, rd, rdd = reference_rows(names)
    n = r.shape[1]
    du = np.zeros_like(r) if delta_u is None else delta_u
    cmd = trial_command(list(names), dt, r, rd, rdd, du, release_s=0.2)
    tfs = np.round(cmd.time_s * 1e9).astype(np.int64)
    sims = [SliderSimulation(LinearFrictionPlant.rigid(), dt, 10),
            SliderSimulation(LinearFrictionPlant.rigid(RigidParams(mass_kg=Z_MASS)), dt, 10)]
    gains = [JTCGains(jtc_topics.DEFAULT_GAIN_P_N_PER_M, jtc_topics.DEFAULT_GAIN_D_NS_PER_M),
             JTCGains(Z_P, Z_D)]
    jtc = JTCStandIn(sims[:len(names)], list(names), gains[:len(names)], 5.7)
    jtc.set_trajectory(SampledTrajectory(tfs, cmd.positions, cmd.velocities,
                                         cmd.accelerations, cmd.effort, start_ns=START))
    t0 = START - 20 * MS + 300_000             # the driver's own grid, 0.3 ms off the start
    states = []
    for k in range(n + 60):
        t = t0 + k * MS
        ys, vs, _ = jtc.update(k, t)
        states.append((t, ys, vs))
    traj = Trajectory(START, START - 500 * MS, tuple(names), tfs, cmd.positions, cmd.velocities,
                      cmd.accelerations, cmd.effort)
    return (dt, r, rd), traj, states


def write_bag(path: Path, traj: Trajectory | None, states, names=('slider',),
              reverse_every_other: bool = False) -> Path:
    """The trajectory alone, or the joint states alone (their names ``names``; with
    ``reverse_every_other`` every second message lists its joints the other way round).
    """
    from rclpy.qos import QoSProfile
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.jtc_bags import write_trajectory_bag
    from ilc_motion.bag_writer import OpenBag
    from ilc_motion.recorder_topics import TopicSpec
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    if traj is not None:   # the trajectory in its own bag first, then merged by topic
        write_trajectory_bag(path, TOPIC, traj, stamp_ns=traj.receive_ns)
        return path
    spec = TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', QoSProfile(depth=10))
    bag = OpenBag(path, [(spec, '/joint_states')])
    for i, (t, ys, vs) in enumerate(states):   # received in list order, 0.2 ms after
        flip = reverse_every_other and i % 2 == 1
        order = slice(None, None, -1) if flip else slice(None)
        msg = T['sensor_msgs/msg/JointState'](
            header=T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=t // 10**9, nanosec=t % 10**9),
                frame_id=''),
            name=list(names)[order],
            position=np.ascontiguousarray(np.array(ys, dtype=float)[order]),
            velocity=np.ascontiguousarray(np.array(vs, dtype=float)[order]),
            effort=np.zeros(len(ys)))
        recv = states[0][0] + i * MS + 200_000
        bag.write('/joint_states', recv, bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/JointState')))
    bag.close()
    return path


def trial_bag(tmp_path: Path, traj, states, names=('slider',),
              reverse_every_other: bool = False) -> Path:
    """A bag holding both topics (the recorder writes one bag per trial likewise)."""
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from ilc_motion.bag_writer import OpenBag
    from ilc_motion.recorder_topics import TopicSpec
    parts = [write_bag(tmp_path / 'part_traj', traj, None),
             write_bag(tmp_path / 'part_js', None, states, names, reverse_every_other)]
    out = tmp_path / 'trial'
    specs = [(TopicSpec(TOPIC, 'trajectory_msgs/msg/JointTrajectory', QoSProfile(depth=10)),
              TOPIC),
             (TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', QoSProfile(depth=10)),
              '/joint_states')]
    bag = OpenBag(out, specs)
    with AnyReader(parts, default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, stamp, raw in reader.messages():
            bag.write(conn.topic, stamp, bytes(raw))
    bag.close()
    return out


def expected_next(learn_from_bag, states, names, r, rd, dt, delta_u, jtc_p=None, jtc_d=None):
    """The law on the resampled states (jtc_learner's defaults unless given)."""
    from ilc_controller.jtc_learner_params import PARAMETERS
    d = {s.name: s.default for s in PARAMETERS}
    t = np.array([s[0] for s in states])
    n = r.shape[1]
    res = resample_joint_states((t - START) * 1e-9, list(names), np.array([s[1] for s in states]),
                                np.array([s[2] for s in states]), np.arange(n) * dt, list(names))
    sig = trial_signals(r, rd, res, delta_u, dt)
    st = ILCSettings(d['kp'], d['kd_s'], d['lead_samples'], d['learning_signal'],
                     d['q_cutoff_hz'], d['q_order'])
    nj = len(names)
    learning = JTCLearning(LearnerConfig('pd_type', (st,) * nj, tuple(names), resume=False),
                           dt, jtc_p if jtc_p is not None else [d['jtc_p']] * nj,
                           jtc_d if jtc_d is not None else [d['jtc_d']] * nj)
    return learning.update(delta_u, sig)


@pytest.fixture(scope='module')
def learn_from_bag(load_script) -> ModuleType:
    """scripts/learn_from_bag.py, the command under test."""
    return load_script('learn_from_bag')


def test_next_feedforward_equals_the_learning_law(learn_from_bag: ModuleType, tmp_path: Path,
                                                  capsys) -> None:
    (dt, r, rd), traj, states = run_trial()
    n = r.shape[1]
    bag = trial_bag(tmp_path, traj, states)
    out = tmp_path / 'next'
    assert learn_from_bag.main([str(bag), '--out', str(out)] + G) == 0
    printed = capsys.readouterr().out
    assert 'max|e|' in printed and 'next.yaml' in printed
    expected, metrics, _ = expected_next(learn_from_bag, states, ('slider',), r, rd, dt,
                                         np.zeros((1, n)))
    assert 1e-3 < metrics.max_abs_error_m < 1e-2      # PD alone moved and lagged
    nxt = trajectory_from_yaml(out.with_suffix('.yaml'))
    # stamped one trial later (never 0: the next record -> learn knows its start)
    assert nxt.start_ns == traj.start_ns + int(traj.tfs_ns[-1]) + 1_000_000_000
    assert nxt.names == ('slider',)
    # Δu_{k+1} also as .npy (n_joints, N) [N] and CSV (t_s, slider_N)
    np.testing.assert_allclose(np.load(tmp_path / 'next.npy'), expected, rtol=0, atol=1e-9)
    table = np.loadtxt(tmp_path / 'next.csv', delimiter=',', skiprows=1)
    assert (tmp_path / 'next.csv').read_text().splitlines()[0] == 't_s,slider_N'
    np.testing.assert_allclose(table[:, 1], expected[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(table[:, 0], np.arange(n) * dt, rtol=0, atol=1e-12)
    assert nxt.tfs_ns.size == n + 1                    # + the release point
    np.testing.assert_allclose(nxt.effort[1:n, 0], expected[0, :n - 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(nxt.positions[:n, 0], r[0], atol=0)
    [in_bag] = read_trajectories(out, TOPIC)           # the one-message bag
    np.testing.assert_array_equal(in_bag.effort, nxt.effort)
    # The same with the reference from an ilc-motion bag's /reference topic.
    from ilc_motion.jtc_bags import write_trajectory_bag
    ref_traj = Trajectory(0, 0, ('slider',), traj.tfs_ns[:n], traj.positions[:n],
                          traj.velocities[:n], traj.accelerations[:n], None)
    ref_bag = write_trajectory_bag(tmp_path / 'refbag', '/reference', ref_traj)
    assert learn_from_bag.main([str(bag), '--reference', str(ref_bag),
                                '--out', str(tmp_path / 'next_ref')] + G) == 0
    np.testing.assert_array_equal(trajectory_from_yaml(tmp_path / 'next_ref.yaml').effort,
                                  nxt.effort)
    capsys.readouterr()
    # Learning again from a trial run with that feed-forward lowers the error.
    _, traj2, states2 = run_trial(expected)
    (tmp_path / 'second').mkdir()
    bag2 = trial_bag(tmp_path / 'second', traj2, states2)
    assert learn_from_bag.main([str(bag2), '--out', str(tmp_path / 'next2')] + G) == 0
    assert float(capsys.readouterr().out.split('max|e| ')[1].split(' m')[0]) < \
        0.5 * metrics.max_abs_error_m


def test_two_joints(learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    """A 2-joint bag (joint_states naming the joints in alternating orders): the
    next feed-forward is each joint's law on its own states, with its own JTC gains;
    a second trial with it lowers every joint's error.
    """
    names = ('x', 'z')
    (dt, r, rd), traj, states = run_trial(names=names)
    n = r.shape[1]
    bag = trial_bag(tmp_path, traj, states, names, reverse_every_other=True)
    out = tmp_path / 'next'
    gains = ['--jtc-p', f'{jtc_topics.DEFAULT_GAIN_P_N_PER_M},{Z_P}',
             '--jtc-d', f'{jtc_topics.DEFAULT_GAIN_D_NS_PER_M},{Z_D}']
    assert learn_from_bag.main([str(bag), '--out', str(out)] + gains) == 0
    printed = capsys.readouterr().out
    assert '2 joint(s)' in printed and '\n  x: max|e|' in printed and '\n  z: max|e|' in printed
    expected, _, per_joint = expected_next(
        learn_from_bag, states, names, r, rd, dt, np.zeros((2, n)),
        [jtc_topics.DEFAULT_GAIN_P_N_PER_M, Z_P], [jtc_topics.DEFAULT_GAIN_D_NS_PER_M, Z_D])
    assert all(1e-4 < m.max_abs_error_m < 1e-2 for m in per_joint), per_joint
    nxt = trajectory_from_yaml(out.with_suffix('.yaml'))
    assert nxt.names == names and nxt.positions.shape == (n + 1, 2)
    np.testing.assert_allclose(nxt.effort[1:n].T, expected[:, :n - 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(nxt.positions[:n].T, r, atol=0)
    [in_bag] = read_trajectories(out, TOPIC)
    np.testing.assert_array_equal(in_bag.effort, nxt.effort)
    # the second trial, run with the learned feed-forward: every joint's error falls
    _, traj2, states2 = run_trial(expected, names)
    (tmp_path / 'second').mkdir()
    bag2 = trial_bag(tmp_path / 'second', traj2, states2, names)
    assert learn_from_bag.main([str(bag2), '--out', str(tmp_path / 'next2')] + gains) == 0
    _, _, per_joint2 = expected_next(
        learn_from_bag, states2, names, r, rd, dt, expected,
        [jtc_topics.DEFAULT_GAIN_P_N_PER_M, Z_P], [jtc_topics.DEFAULT_GAIN_D_NS_PER_M, Z_D])
    for first, second in zip(per_joint, per_joint2):
        assert second.max_abs_error_m < 0.5 * first.max_abs_error_m, (per_joint, per_joint2)
    capsys.readouterr()
    # refusals: joint_states of other joints, a trajectory for other joints, a
    # per-joint option with the wrong count
    (tmp_path / 'names').mkdir()
    bad = trial_bag(tmp_path / 'names', traj, states, ('x', 'y'))
    assert learn_from_bag.main([str(bad), '--out', str(tmp_path / 'a')] + G) == 1
    assert ("message 0: joint names ['x', 'y'] do not match the reference ['x', 'z']: "
            "missing ['z'], unexpected ['y']") in capsys.readouterr().err
    other = Trajectory(traj.start_ns, traj.receive_ns, ('x', 'y'), traj.tfs_ns, traj.positions,
                       traj.velocities, traj.accelerations, traj.effort)
    (tmp_path / 'cmd').mkdir()
    bad = trial_bag(tmp_path / 'cmd', other, states, names)
    ref_yaml = tmp_path / 'ref.yaml'
    from ilc_motion.jtc_bags import trajectory_to_yaml
    ref_yaml.write_text(trajectory_to_yaml(traj))
    assert learn_from_bag.main([str(bad), '--reference', str(ref_yaml),
                                '--out', str(tmp_path / 'b')] + G) == 1
    assert ("the commanded trajectory names the joints ['x', 'y'], the reference ['x', 'z']"
            in capsys.readouterr().err)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'c'),
                                '--jtc-p', '1,2,3', '--jtc-d', '1']) == 2
    assert '--jtc-p: 3 values for the 2 joints' in capsys.readouterr().err
    for name in 'abc':
        assert not (tmp_path / name).exists() and not (tmp_path / f'{name}.yaml').exists()


def test_bad_bags_are_refused(learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    _, traj, states = run_trial()
    # no /joint_states
    only_traj = write_bag(tmp_path / 'only_traj', traj, None)
    assert learn_from_bag.main([str(only_traj), '--out', str(tmp_path / 'a')] + G) == 1
    assert 'no /joint_states message' in capsys.readouterr().err
    # names that do not match
    (tmp_path / 'names').mkdir()
    bag = trial_bag(tmp_path / 'names', traj, states, names=('elbow',))
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'b')] + G) == 1
    assert "joint names ['elbow'] do not match the reference ['slider']" in \
        capsys.readouterr().err
    # stamps that go back
    swapped = list(states)
    swapped[100], swapped[101] = swapped[101], swapped[100]
    (tmp_path / 'back').mkdir()
    bag = trial_bag(tmp_path / 'back', traj, swapped)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'c')] + G) == 1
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
                                '--out', str(tmp_path / 'd')] + G) == 1
    assert 'fewer than the reference' in capsys.readouterr().err
    for name in 'abcd':
        assert not (tmp_path / name).exists() and not (tmp_path / f'{name}.yaml').exists()


def test_the_robot_gains_are_required_or_read_from_its_controller_yaml(
        learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    """No silent slider gains: without --jtc-p/--jtc-d or --controller-yaml, exit 2; the
    ros2_control JTC parameter file's gains.<joint>.p/d give the same Δu as the flags.
    """
    _, traj, states = run_trial()
    bag = trial_bag(tmp_path, traj, states)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'a')]) == 2
    err = capsys.readouterr().err
    assert 'give its gains, --jtc-p and --jtc-d' in err and len(err.splitlines()) == 1
    assert not (tmp_path / 'a').exists()
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'flags')] + G) == 0
    yaml_file = tmp_path / 'controllers.yaml'
    yaml_file.write_text(
        'joint_trajectory_controller:\n  ros__parameters:\n    joints: [slider]\n'
        '    command_interfaces: [effort]\n    gains:\n'
        f'      slider: {{p: {jtc_topics.DEFAULT_GAIN_P_N_PER_M}, '
        f'd: {jtc_topics.DEFAULT_GAIN_D_NS_PER_M}, i: 0.0}}\n')
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'yaml'),
                                '--controller-yaml', str(yaml_file)]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / 'yaml.npy'), np.load(tmp_path / 'flags.npy'))
    # other gains give another Δu (the gains are used)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'other'), '--jtc-p', '100',
                                '--jtc-d', '1']) == 0
    assert not np.allclose(np.load(tmp_path / 'other.npy'), np.load(tmp_path / 'flags.npy'))
    # 'error' learning needs no gains
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'err'), '--learning-signal',
                                'error', '--kp', '100', '--kd-s', '2']) == 0
    capsys.readouterr()
    yaml_file.write_text('joint_trajectory_controller:\n  ros__parameters:\n    gains:\n'
                         '      elbow: {p: 1.0}\n')
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'b'),
                                '--controller-yaml', str(yaml_file)]) == 2
    assert "no gains.<joint>.p for ['slider']" in capsys.readouterr().err


def test_a_truncated_empty_or_foreign_bag_is_one_line_and_exit_1(
        learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    """Bad input of every kind: one line on stderr, exit code 1, nothing written."""
    import shutil
    _, traj, states = run_trial()
    bag = trial_bag(tmp_path, traj, states)
    cut = tmp_path / 'cut'
    shutil.copytree(bag, cut)
    [mcap] = cut.glob('*.mcap')
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])   # truncated
    empty = tmp_path / 'empty'
    empty.mkdir()
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    (foreign / 'metadata.yaml').write_text('not: a bag\n')
    for i, path in enumerate((cut, empty, foreign, tmp_path / 'nowhere')):
        out = tmp_path / f'out{i}'
        assert learn_from_bag.main([str(path), '--out', str(out)] + G) == 1, path
        err = capsys.readouterr().err
        assert err.startswith('learn_from_bag: error: ') and len(err.splitlines()) == 1, err
        assert not out.exists() and not out.with_name(out.name + '.npy').exists()
    # too large a gap: 60 ms of joint_states missing
    holey = [s for s in states if not 200 * MS < s[0] - START < 260 * MS]
    (tmp_path / 'gap').mkdir()
    gap = trial_bag(tmp_path / 'gap', traj, holey)
    assert learn_from_bag.main([str(gap), '--out', str(tmp_path / 'g')] + G) == 1
    assert 'longer than max_gap_s' in capsys.readouterr().err
    assert learn_from_bag.main([str(gap), '--out', str(tmp_path / 'g'), '--max-gap-s', '0.07']
                               + G) == 0


def test_help_names_inputs_outputs_units_and_exit_codes(learn_from_bag: ModuleType,
                                                        capsys) -> None:
    with pytest.raises(SystemExit):
        learn_from_bag.main(['--help'])
    text = capsys.readouterr().out
    for word in ('Inputs', 'Outputs', 'NEXT.npy', 'NEXT.csv', '[N/m]', 'Exit codes',
                 '--controller-yaml', '--law', '--model-file'):
        assert word in text, word
