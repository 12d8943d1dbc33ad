#!/usr/bin/env python3
"""Learn the next feed-forward offline from one trial recorded on any robot with a
JointTrajectoryController (JTC) whose command interface takes an effort feed-forward.

    scripts/ros_env.sh python scripts/learn_from_bag.py BAG --out NEXT
        (--jtc-p P[,P...] --jtc-d D[,D...] | --controller-yaml CONTROLLER.yaml)
        [--reference REF] [--controller joint_trajectory_controller]
        [--joint-states /joint_states] [--trajectory-index -1] [--law LAW ...]

Inputs
  BAG: a rosbag2 bag (MCAP or sqlite3) of one trial: the robot's /joint_states
    (sensor_msgs/JointState: positions [m or rad], velocities [m/s or rad/s]) and the
    JointTrajectory commanded on /<controller>/joint_trajectory (the last one, or
    --trajectory-index) with its start in header.stamp (not 0). Every joint_states
    message must name the trajectory's joints (any order: mapped by name).
  The robot's feedback gains, to rebuild its PD output p·e + d·ė [N] (learning_signal
    'feedback'): --jtc-p [N/m] and --jtc-d [N·s/m] (one value, or one per joint a,b,...
    in the reference's joint order), or --controller-yaml, the controller's ros2_control
    parameter file (``gains: {<joint>: {p: .., d: ..}}`` as joint_trajectory_controller
    reads it). Not needed with --learning-signal error.
  Or BAG is a trial bag of this project's runs (ilc/trial_data, runs/<run>/bags/trial_k):
    then ilc_learner's own learner learns Δu_{k+1} [A] from it, with the run's learner
    parameters (<run>/params.yaml) and design model (<run>/design_model.yaml; a MIMO law
    over all joints at once) under the law flags, and writes NEXT.npy and NEXT.csv
    (t_s, <joint>_A): the Δu_{k+1} the live learner published (ilc_motion.learn_trial_bag).
  REF (optional): the reference, a YAML JointTrajectory as written here or an
    ilc-motion bag with /reference; by default the commanded points on the uniform grid.
  The law: --law (pd_type, norm_optimal, gradient, inverse) and its parameters (the
    flags below, jtc_learner's parameters); the model-based laws need --model-file,
    the design model of the robot's closed loop with Δu in N.

Method: /joint_states are placed on the driver's clock estimated from their jittered
  stamps where that explains the positions better than the stamps (--stamp-grid auto)
  and resampled onto start + n·dt (ilc_controller.resample);
  samples filled across dropped messages or a gap are not learned from (their Δu is
  kept) nor in max|e|; Δu_k is the trajectory's effort (the JTC's one-sample look-ahead
  undone); the learner (ilc_controller.learner.Learner, the live learners' own) gives
  Δu_{k+1}.

Outputs (NEXT is --out)
  NEXT.yaml  the next trial's JointTrajectory (as ``ros2 topic pub`` takes it), Δu_{k+1}
             in the points' effort [N or N·m] (point n carries Δu[n−1]), then a release
             point; header.stamp = the recorded start + the recorded trajectory's length
             + 1 s (never 0), or --start-stamp.
  NEXT/      the same message in a one-message MCAP bag on the JTC topic; send it with
             ``scripts/replay_bag.py NEXT --restamp 2`` (header.stamp = now + 2 s), record
             the trial, learn again: the loop iterates.
  NEXT.npy   Δu_{k+1}, float64 (n_joints, N) [N or N·m], rows in the reference's order.
  NEXT.csv   t_s and one column per joint '<joint>_N': Δu_{k+1} on the grid.

Exit codes: 0 written; 1 bad input (unreadable, truncated, empty or foreign bag, a
missing topic or joint, too large a gap, a refused trial: one line on stderr);
2 bad arguments (missing gains, a bad value).

Example (a bag of scripts/demo_jtc_bag.py, the slider's JTC gains):
  scripts/ros_env.sh python scripts/demo_jtc_bag.py --out trial0
  scripts/ros_env.sh python scripts/learn_from_bag.py trial0 --out next1 \
      --jtc-p 1184.46 --jtc-d 23.37
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ilc_motion.bags import BagError
from ilc_motion.learn_trial_bag import is_trial_bag, learn_trial_bag

EXIT_OK, EXIT_BAD_INPUT, EXIT_BAD_ARGS = 0, 1, 2
#: argparse dest prefix of the generated parameter flags.
_DEST = 'param.'


class ArgumentsError(ValueError):
    """The arguments do not make a learner (exit code 2)."""


def _specs() -> tuple[Any, ...]:
    from ilc_controller.jtc_learner_params import (GAIN_PARAMETERS, LAW_PARAMETERS,
                                                   RESAMPLE_PARAMETERS)
    return LAW_PARAMETERS + RESAMPLE_PARAMETERS + GAIN_PARAMETERS


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from ilc_motion.law_flags import flag_of
    from ilc_motion_common import jtc_topics
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                epilog=__doc__.split('\n\n', 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', type=Path, help='the recorded trial (rosbag2 directory)')
    p.add_argument('--out', type=Path, required=True,
                   help='NEXT: writes NEXT.yaml, NEXT/, NEXT.npy, NEXT.csv')
    p.add_argument('--reference', type=Path, default=None)
    p.add_argument('--controller', default=jtc_topics.DEFAULT_CONTROLLER)
    p.add_argument('--controller-yaml', type=Path, default=None,
                   help="the controller's parameter file: the gains.<joint>.p/d")
    p.add_argument('--joint-states', default='/' + jtc_topics.JOINT_STATES)
    p.add_argument('--trajectory-index', type=int, default=-1)
    p.add_argument('--start-stamp', type=int, default=None,
                   help="the output's header.stamp [ns since the epoch], > 0")
    group = p.add_argument_group("learner parameters (jtc_learner's ParamSpecs)")
    for spec in _specs():
        gain = spec.name in ('jtc_p', 'jtc_d')
        default = 'required for feedback' if gain else repr(spec.default)
        group.add_argument(flag_of(spec.name), dest=_DEST + spec.name, default=None,
                           choices=spec.choices,
                           help=f'{spec.description} [default {default}'.replace('%', '%%')
                           + ('; one, or one per joint a,b,...' if spec.per_joint else '')
                           + ']')
    return p.parse_args(argv)


def _values(text: str, spec: Any, names: Sequence[str]) -> list[Any]:
    """A flag's value(s): one for every joint, or (per-joint parameters) one per joint."""
    from ilc_motion.law_flags import flag_of, parse_value
    parts = text.split(',') if spec.per_joint else [text]
    if len(parts) not in (1, len(names)):
        raise ArgumentsError(f'{flag_of(spec.name)}: {len(parts)} values for the '
                             f'{len(names)} joints {list(names)}')
    try:
        out = [parse_value(x, flag_of(spec.name)) for x in parts]
    except argparse.ArgumentTypeError as exc:
        raise ArgumentsError(str(exc)) from None
    kind = type(spec.default)
    for v in out:
        ok = isinstance(v, kind) or (kind is float and isinstance(v, int)
                                     and not isinstance(v, bool))
        if not ok or (spec.min_value is not None and not spec.min_value <= v <= spec.max_value):
            raise ArgumentsError(f'{flag_of(spec.name)} = {v!r}: want a {kind.__name__}'
                                 + (f' in [{spec.min_value:g}, {spec.max_value:g}]'
                                    if spec.min_value is not None else ''))
    return [float(v) if kind is float else v for v in out] * (len(names) // len(out))


def controller_gains(path: Path, names: Sequence[str]) -> tuple[list[float], list[float]]:
    """(p [N/m], d [N·s/m]) per joint from a ros2_control controller YAML (the first
    ``gains:`` mapping found, ``gains.<joint>.p`` / ``.d``; d missing = 0).
    """
    import yaml
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ArgumentsError(f'--controller-yaml {path}: {exc}') from None
    stack, gains = [doc], None
    while stack and gains is None:
        node = stack.pop()
        if isinstance(node, dict):
            gains = node.get('gains') if isinstance(node.get('gains'), dict) else None
            stack.extend(v for v in node.values() if isinstance(v, dict))
    if gains is None:
        raise ArgumentsError(f'--controller-yaml {path}: no gains: mapping')
    missing = [j for j in names if not isinstance(gains.get(j), dict) or 'p' not in gains[j]]
    if missing:
        raise ArgumentsError(f'--controller-yaml {path}: no gains.<joint>.p for {missing}')
    return ([float(gains[j]['p']) for j in names],
            [float(gains[j].get('d', 0.0)) for j in names])


def learner_params(args: argparse.Namespace, names: Sequence[str]
                   ) -> tuple[dict[str, Any], list[Any], list[Any]]:
    """(parameter values with per-joint ``<joint>.<name>``, p, d per joint) from the
    specs' defaults and the flags; ArgumentsError without the robot's gains.
    """
    params: dict[str, Any] = {s.name: s.default for s in _specs()}
    params['joint_names'] = list(names)
    for spec in _specs():
        text = getattr(args, _DEST + spec.name)
        if text is None:
            continue
        values = _values(text, spec, names)
        params[spec.name] = values[0]
        if spec.per_joint:
            params.update({f'{j}.{spec.name}': v for j, v in zip(names, values)})
    given = [getattr(args, _DEST + g) is not None for g in ('jtc_p', 'jtc_d')]
    if args.controller_yaml is not None:
        if any(given):
            raise ArgumentsError('give the gains once: --controller-yaml or --jtc-p/--jtc-d')
        p, d = controller_gains(args.controller_yaml, names)
    elif all(given):
        p = [params[f'{j}.jtc_p'] for j in names]
        d = [params[f'{j}.jtc_d'] for j in names]
    elif params['learning_signal'] == 'feedback':
        raise ArgumentsError("learning from 'feedback' rebuilds the robot's PD output: give "
                             'its gains, --jtc-p and --jtc-d [N/m, N·s/m], or --controller-yaml')
    else:
        p = d = [0.0] * len(names)
    return params, p, d


def _check_jtc_law(params: dict[str, Any]) -> None:
    """ArgumentsError for a law that makes no sense on a JTC bag: constrained without a
    rate limit or error tube (the JTC's effort is not limited here: it would be the
    unconstrained norm-optimal step under another name).
    """
    if params['law'] == 'constrained' and not (params['constrained_rate_limit_a_per_s'] > 0.0
                                               or params['constrained_error_tube_m'] > 0.0):
        raise ArgumentsError('law constrained on a JTC bag needs a limit: the effort is not '
                             'limited here; give --constrained-rate-limit-a-per-s or '
                             '--constrained-error-tube-m, or use --law norm_optimal')


def _reading(path: Path, read: Callable[..., Any], *args: Any) -> Any:
    """``read(path, *args)``; any failure of the bag reader as one BagError line."""
    try:
        return read(path, *args)
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags / mcap errors of a bad bag
        raise BagError(f'{path}: not a readable rosbag2 bag ({type(exc).__name__}: '
                       f'{exc})') from None


def _uniform_prefix(tfs_ns: np.ndarray) -> tuple[int, int]:
    """(dt [ns], N): the points at n·dt from 0."""
    if tfs_ns.size < 2 or tfs_ns[0] != 0:
        raise BagError('the trajectory must start at time_from_start 0 with >= 2 points')
    dt = int(tfs_ns[1] - tfs_ns[0])
    n = 1
    while n < tfs_ns.size and tfs_ns[n] == n * dt:
        n += 1
    return dt, n


def _points_as_rows(traj: Any, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first n points' positions, velocities, accelerations as (n_joints, N)
    (zeros for a field the points do not carry).
    """
    zeros = np.zeros((len(traj.names), n))
    return (traj.positions[:n].T.copy(),
            traj.velocities[:n].T.copy() if traj.velocities is not None else zeros,
            traj.accelerations[:n].T.copy() if traj.accelerations is not None else zeros)


def _commanded(args: argparse.Namespace, topic: str) -> Any:
    """The commanded trajectory of the trial (BagError)."""
    from ilc_motion.jtc_bags import read_trajectories
    if not args.bag.exists():
        raise BagError(f'{args.bag}: no such bag')
    trajs = _reading(args.bag, read_trajectories, topic)
    try:
        cmd = trajs[args.trajectory_index]
    except IndexError:
        raise BagError(f'{args.bag}: {len(trajs)} trajectories on {topic}, no index '
                       f'{args.trajectory_index}') from None
    if cmd.start_ns == 0:
        raise BagError(f'{args.bag}: the trajectory has header.stamp 0 (start "when received"), '
                       'so its start is unknown; command trials with an explicit start stamp '
                       '(replay_bag.py --restamp, jtc_learner)')
    return cmd


def _reference(args: argparse.Namespace, cmd: Any) -> tuple[tuple[str, ...], int, int, Any]:
    """(joint names, dt [ns], N, (r, ṙ, r̈) each (n_joints, N)) of the reference."""
    from ilc_motion import bags
    from ilc_motion.jtc_bags import trajectory_from_yaml
    if args.reference is None:
        dt_ns, n = _uniform_prefix(cmd.tfs_ns)
        return tuple(cmd.names), dt_ns, n, _points_as_rows(cmd, n)
    if args.reference.is_dir():
        ref = _reading(args.reference, bags.read_reference)
        return (tuple(ref.joint_names), int(round(ref.dt * 1e9)), ref.n,
                (ref.position, ref.velocity, ref.acceleration))
    ref_t = _reading(args.reference, trajectory_from_yaml)
    dt_ns, n = _uniform_prefix(ref_t.tfs_ns)
    return tuple(ref_t.names), dt_ns, n, _points_as_rows(ref_t, n)


def learn(args: argparse.Namespace) -> str:
    """Learn from the bag and write the outputs; the summary to print (BagError,
    ResampleError, ValueError: bad input; ArgumentsError: bad arguments).
    """
    from ilc_controller.jtc_trial import (JTCLearning, delta_u_from_effort, trial_command,
                                          trial_signals)
    from ilc_controller.learner import learner_config
    from ilc_controller.resample import ResampleSettings, resample_joint_states
    from ilc_motion.jtc_bags import read_joint_states
    from ilc_motion_common import jtc_topics
    out_bag = args.out
    if out_bag.exists():
        raise ArgumentsError(f'{out_bag} exists: choose another --out')
    if args.bag.exists() and (trial := is_trial_bag(args.bag)) is not None:
        return _learn_trial_bag(args, trial)
    topic = '/' + jtc_topics.trajectory_topic(args.controller)
    cmd = _commanded(args, topic)
    names, dt_ns, n, (r, rd, rdd) = _reference(args, cmd)
    params, p, d = learner_params(args, names)
    _check_jtc_law(params)
    try:
        config = learner_config({**params, 'resume': False})
        resample = ResampleSettings(params['max_gap_s'], params['resample_method'],
                                    params['stamp_grid'])
    except ValueError as exc:
        raise ArgumentsError(str(exc)) from None
    cmd_dt, cmd_n = _uniform_prefix(cmd.tfs_ns)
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
    js = _reading(args.bag, read_joint_states, args.joint_states, names)
    res = resample_joint_states((js.stamp_ns - cmd.start_ns) * 1e-9, js.names, js.position,
                                js.velocity, np.arange(n) * dt, names, resample)
    signals = trial_signals(r, rd, res, delta_u, dt)
    try:
        learning = JTCLearning(config, dt, p, d)
    except ValueError as exc:
        raise ArgumentsError(str(exc)) from None
    next_du, metrics, per_joint = learning.update(delta_u, signals, res.filled)
    nxt = trial_command(names, dt, r, rd, rdd, next_du, release_s=params['release_s'])
    start = args.start_stamp if args.start_stamp is not None else (
        cmd.start_ns + int(cmd.tfs_ns[-1]) + 1_000_000_000)
    if start <= 0:
        raise ArgumentsError(f'--start-stamp {start}: must be > 0')
    written = write_outputs(args.out, topic, names, nxt, next_du, dt, start)
    joints = ''.join(f'\n  {j}: max|e| {m.max_abs_error_m:.3e} m, rms {m.rms_error_m:.3e} m, '
                     f'next max|Δu| {float(np.max(np.abs(du))):.3f} N'
                     for j, m, du in zip(names, per_joint, next_du))
    return (f'trial: max|e| {metrics.max_abs_error_m:.3e} m, rms {metrics.rms_error_m:.3e} m '
            f'over {n} samples and {len(names)} joint(s), law {config.law}{joints}\n'
            f'joint_states: {res.report.describe()}\n'
            f'next feed-forward: max|Δu| {float(np.max(np.abs(next_du))):.3f} N -> '
            + ', '.join(str(w) for w in written) + f' (topic {topic})')


def _learn_trial_bag(args: argparse.Namespace, trial: Any) -> str:
    """Learn from a trial bag of this project's runs (``ilc_motion.learn_trial_bag``):
    the law's flags over the run's learner parameters; the JTC's gains do not apply.
    """
    from ilc_controller.jtc_learner_params import GAIN_PARAMETERS
    from ilc_motion.law_flags import flag_of
    names = tuple(trial.joint_names)
    flags: dict[str, Any] = {}
    for spec in _specs():
        text = getattr(args, _DEST + spec.name)
        if text is None:
            continue
        if spec in GAIN_PARAMETERS:
            raise ArgumentsError(f'{flag_of(spec.name)}: {args.bag} is a trial bag of this '
                                 "project (ilc/trial_data): it holds the PD's u_fb, no JTC "
                                 'gains apply')
        values = _values(text, spec, names)
        flags[spec.name] = values[0]
        if spec.per_joint:
            flags.update({f'{j}.{spec.name}': v for j, v in zip(names, values)})
    try:
        return learn_trial_bag(args.bag, trial, args.out, flags)
    except BagError:
        raise
    except ValueError as exc:
        raise ArgumentsError(str(exc)) from None


def write_outputs(out: Path, topic: str, names: Sequence[str], nxt: Any, next_du: np.ndarray,
                  dt: float, start_ns: int) -> list[Path]:
    """NEXT.yaml, NEXT/ (stamped ``start_ns``), NEXT.npy and NEXT.csv (module docstring)."""
    from ilc_motion.jtc_bags import Trajectory, trajectory_to_yaml, write_trajectory_bag
    traj = Trajectory(int(start_ns), 0, tuple(names),
                      np.round(nxt.time_s * 1e9).astype(np.int64), nxt.positions,
                      nxt.velocities, nxt.accelerations, nxt.effort)
    paths = [out.with_name(out.name + ext) for ext in ('.yaml', '.npy', '.csv')]
    paths[0].write_text(trajectory_to_yaml(traj))
    np.save(paths[1], np.asarray(next_du, dtype=np.float64))
    table = np.column_stack([np.arange(next_du.shape[1]) * dt, next_du.T])
    np.savetxt(paths[2], table, delimiter=',', comments='',
               header=','.join(['t_s'] + [f'{j}_N' for j in names]), fmt='%.17g')
    write_trajectory_bag(out, topic, traj)
    return [paths[0], out, paths[1], paths[2]]


def main(argv: Sequence[str] | None = None) -> int:
    """Exit code 0 written, 1 bad input, 2 bad arguments (module docstring)."""
    args = _parse(argv)
    from ilc_controller.resample import ResampleError
    try:
        print(learn(args))
    except ArgumentsError as exc:
        print(f'learn_from_bag: error: {exc}', file=sys.stderr)
        return EXIT_BAD_ARGS
    except (BagError, ResampleError, ValueError, OSError) as exc:
        print(f'learn_from_bag: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
