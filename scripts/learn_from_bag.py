#!/usr/bin/env python3
"""Learn the next feed-forward offline from a trial recorded on any robot.

    scripts/ros_env.sh python scripts/learn_from_bag.py BAG --out NEXT
        [--reference REF] [--controller joint_trajectory_controller]
        [--joint-states /joint_states] [--trajectory-index -1] [ILC options]

BAG is a rosbag2 bag (MCAP or sqlite3) of one trial: ``/joint_states`` and the
JointTrajectory that was commanded on ``/<controller>/joint_trajectory`` (the last
one, or ``--trajectory-index``), for one joint or several: every joint_states
message and the trajectory must name the reference's joints (in any order: mapped
by name); each joint is resampled and learned on its own (one PD-type law per
joint). Its ``header.stamp`` is the trial's start: the
joint states are resampled onto start + n·dt (ilc_controller.resample), and Δu_k
is the trajectory's ``effort`` (undoing the JTC's one-sample look-ahead; zeros if
the points carry none). The reference is REF (a YAML JointTrajectory as written by
this command, or an ilc-motion bag with ``/reference``), or by default the
commanded points on the uniform time grid (the release point left out).

Writes NEXT.yaml (the next trial's JointTrajectory, as ``ros2 topic pub`` takes it)
and NEXT/ (a one-message MCAP bag on the JTC topic: ``scripts/replay_bag.py NEXT``
sends it). Its ``header.stamp`` is 0: the JTC starts it when it arrives, so send it
with the robot at rest at the first point.

The ILC options default to jtc_learner's parameters (config/jtc_learner.yaml);
``--kp``, ``--kd-s``, ``--jtc-p`` and ``--jtc-d`` take one value for every joint or
one per joint, comma-separated in the reference's joint order (``--jtc-p 1184.46,600``).
Exit codes: 0 written, 1 bad input (the message says what), 2 bad arguments.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np


from ilc_motion.bags import BagError


def _defaults() -> dict:
    from ilc_controller.jtc_learner_node import PARAMETERS
    from ilc_motion_common.params import spec_defaults
    return spec_defaults(PARAMETERS)


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from ilc_motion_common import jtc_topics
    d = _defaults()
    p = argparse.ArgumentParser(description='Learn the next ILC feed-forward from a bag.')
    p.add_argument('bag', type=Path)
    p.add_argument('--out', type=Path, required=True, help='NEXT: writes NEXT.yaml and NEXT/')
    p.add_argument('--reference', type=Path, default=None)
    p.add_argument('--controller', default=jtc_topics.DEFAULT_CONTROLLER)
    p.add_argument('--joint-states', default='/' + jtc_topics.JOINT_STATES)
    p.add_argument('--trajectory-index', type=int, default=-1)
    for name in ('learning_signal', 'kp', 'kd_s', 'lead_samples', 'q_cutoff_hz', 'q_order',
                 'jtc_p', 'jtc_d', 'max_gap_s', 'resample_method', 'release_s'):
        kind = _floats if name in PER_JOINT_OPTIONS else type(d[name])
        p.add_argument('--' + name.replace('_', '-'), dest=name, default=d[name],
                       type=kind, help=f'default {d[name]!r}'
                       + (' (one, or one per joint: a,b,...)' if name in PER_JOINT_OPTIONS
                          else ''))
    return p.parse_args(argv)


#: Options given once for every joint or once per joint (comma-separated).
PER_JOINT_OPTIONS = ('kp', 'kd_s', 'jtc_p', 'jtc_d')


def _floats(text: str) -> list[float]:
    """'1.5' or '1.5,2' -> [1.5] / [1.5, 2.0] (argparse type)."""
    try:
        return [float(x) for x in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: give a number or numbers a,b,...') from None


def _per_joint(value: float | list[float], names: Sequence[str], option: str) -> list[float]:
    """An option's value for each joint (one for all, or one per joint)."""
    values = value if isinstance(value, list) else [value]
    if len(values) == 1:
        return values * len(names)
    if len(values) != len(names):
        raise BagError(f'--{option.replace("_", "-")}: {len(values)} values for the '
                       f'{len(names)} joints {list(names)}')
    return list(values)


def _uniform_prefix(tfs_ns: np.ndarray) -> tuple[int, int]:
    """(dt [ns], N): the points at n·dt from 0."""
    if tfs_ns.size < 2 or tfs_ns[0] != 0:
        raise BagError('the trajectory must start at time_from_start 0 with >= 2 points')
    dt = int(tfs_ns[1] - tfs_ns[0])
    n = 1
    while n < tfs_ns.size and tfs_ns[n] == n * dt:
        n += 1
    return dt, n


def _points_as_rows(traj, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first n points' positions, velocities, accelerations as (n_joints, N)
    (zeros for a field the points do not carry).
    """
    zeros = np.zeros((len(traj.names), n))
    return (traj.positions[:n].T.copy(),
            traj.velocities[:n].T.copy() if traj.velocities is not None else zeros,
            traj.accelerations[:n].T.copy() if traj.accelerations is not None else zeros)


def learn(args: argparse.Namespace) -> str:
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.jtc_trial import (JTCLearning, delta_u_from_effort, trial_command,
                                          trial_signals)
    from ilc_controller.resample import ResampleSettings, resample_joint_states
    from ilc_motion import bags
    from ilc_motion.jtc_bags import (Trajectory, read_joint_states, read_trajectories,
                                     trajectory_from_yaml, trajectory_to_yaml,
                                     write_trajectory_bag)
    from ilc_motion_common import jtc_topics
    if not args.bag.exists():
        raise BagError(f'{args.bag}: no such bag')
    out_yaml, out_bag = args.out.with_suffix('.yaml'), args.out
    if out_bag.exists():
        raise BagError(f'{out_bag} exists: choose another --out')
    topic = '/' + jtc_topics.trajectory_topic(args.controller)
    trajs = read_trajectories(args.bag, topic)
    try:
        cmd = trajs[args.trajectory_index]
    except IndexError:
        raise BagError(f'{args.bag}: {len(trajs)} trajectories on {topic}, no index '
                       f'{args.trajectory_index}') from None
    if cmd.start_ns == 0:
        raise BagError(f'{args.bag}: the trajectory has header.stamp 0 (start "when received"), '
                       'so its start is unknown; command trials with an explicit start stamp '
                       '(jtc_learner does)')
    cmd_dt, cmd_n = _uniform_prefix(cmd.tfs_ns)
    # The reference: r, ṙ, r̈ on the grid ((n_joints, N) each), and its joint names.
    if args.reference is None:
        names, dt_ns, n = cmd.names, cmd_dt, cmd_n
        r, rd, rdd = _points_as_rows(cmd, n)
    elif args.reference.is_dir():
        ref = bags.read_reference(args.reference)
        names, dt_ns, n = tuple(ref.joint_names), int(round(ref.dt * 1e9)), ref.n
        r, rd, rdd = ref.position, ref.velocity, ref.acceleration   # (n_joints, N)
    else:
        ref_t = trajectory_from_yaml(args.reference)
        dt_ns, n = _uniform_prefix(ref_t.tfs_ns)
        names = ref_t.names
        r, rd, rdd = _points_as_rows(ref_t, n)
    if sorted(cmd.names) != sorted(names) or len(set(cmd.names)) != len(cmd.names):
        raise BagError(f'the commanded trajectory names the joints {list(cmd.names)}, the '
                       f'reference {list(names)}')
    if cmd_dt != dt_ns or cmd_n < n:
        raise BagError(f'the commanded trajectory has {cmd_n} points at {cmd_dt / 1e9} s, '
                       f"fewer than the reference's {n} at {dt_ns / 1e9} s")
    dt = dt_ns / 1e9
    order = [cmd.names.index(j) for j in names]   # the command's columns by name
    delta_u = (delta_u_from_effort(cmd.effort[:n, order].T) if cmd.effort is not None
               else np.zeros((len(names), n)))
    js = read_joint_states(args.bag, args.joint_states, names)
    res = resample_joint_states((js.stamp_ns - cmd.start_ns) * 1e-9, js.names, js.position,
                                js.velocity, np.arange(n) * dt, names,
                                ResampleSettings(args.max_gap_s, args.resample_method))
    signals = trial_signals(r, rd, res, delta_u, dt)
    kp, kd = _per_joint(args.kp, names, 'kp'), _per_joint(args.kd_s, names, 'kd_s')
    learning = JTCLearning([ILCSettings(kp[j], kd[j], args.lead_samples, args.learning_signal,
                                        args.q_cutoff_hz, args.q_order)
                            for j in range(len(names))],
                           dt, _per_joint(args.jtc_p, names, 'jtc_p'),
                           _per_joint(args.jtc_d, names, 'jtc_d'))
    next_du, metrics, per_joint = learning.update(delta_u, signals)
    nxt = trial_command(names, dt, r, rd, rdd, next_du, release_s=args.release_s)
    traj = Trajectory(0, 0, tuple(names), np.round(nxt.time_s * 1e9).astype(np.int64),
                      nxt.positions, nxt.velocities, nxt.accelerations, nxt.effort)
    out_yaml.write_text(trajectory_to_yaml(traj))
    write_trajectory_bag(out_bag, topic, traj)
    joints = ''.join(f'\n  {j}: max|e| {m.max_abs_error_m:.3e} m, rms {m.rms_error_m:.3e} m, '
                     f'next max|Δu| {float(np.max(np.abs(du))):.3f} N'
                     for j, m, du in zip(names, per_joint, next_du))
    return (f'trial: max|e| {metrics.max_abs_error_m:.3e} m, rms {metrics.rms_error_m:.3e} m '
            f'over {n} samples and {len(names)} joint(s){joints}\n'
            f'joint_states: {res.report.describe()}\n'
            f'next feed-forward: max|Δu| {float(np.max(np.abs(next_du))):.3f} N -> '
            f'{out_yaml} and {out_bag} (topic {topic})')


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    from ilc_controller.resample import ResampleError
    try:
        print(learn(args))
    except (BagError, ResampleError, ValueError) as exc:
        print(f'learn_from_bag: error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
