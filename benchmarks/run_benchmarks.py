#!/usr/bin/env python3
"""Benchmarks of the lockstep loop (run on demand: ``make bench``; figures printed).

1. bare rclpy ping-pong between two processes (EventsExecutor, sensor_msgs/JointState,
   10,000 round trips): round trips/s — the ceiling for a lockstep step;
1b. the same ping-pong between two nodes in one process on one EventsExecutor (best
   of ``--repeats``): the ceiling for the composed lockstep host;
2. the lockstep closed loop: slider_sim + pd_controller (started by the launcher) run
   one 10 s trial at 1 kHz: wall time and steps/s (this process serves the reference
   and a zero Δu, as trajectory_server and ilc_learner would);
2b. pd_controller's state callback alone, in one process without transport (the node
   object fed 10,000 serialized JointState messages directly, as its raw subscription
   takes them; the command publish included, no subscriber): best µs per sample over
   4 PD / ILC trials, and one LFFC trial;
3. recording overhead: the same trial with the BagRecorder in this process (composed:
   fed by lockstep_host's record tap, the way the orchestrator records composed runs),
   ``--pairs`` pairs of one plain and one recorded trial in alternating order (a new
   recorder for each recorded trial, its replay taken first): the best of each side,
   and the overhead as the median of the pairs' ratios with a 95 % bootstrap interval;
2c./3c. the same two with slider_sim + pd_controller composed in one process
   (ilc_composition lockstep_host), then the lines
   ``composed lockstep/in-process ping-pong ratio: X.XX`` (composed steps/s over
   in-process round trips/s) and ``composed/separate lockstep speed-up: X.XX``;
4. ILC update time against the trial length N = 10^3 .. 10^6
   (``ilc_controller.ilc.pd_type_update``, without and with a zero-phase Q-filter):
   µs per update and µs per sample (flat = linear growth);
   and the other learning laws (``ilc_controller.laws``: norm-optimal with the LTI and
   the LTV model, gradient, inverse) at the same N, then the lines
   ``norm-optimal update N=10000: X ms`` and ``norm-optimal LTV update N=10000: X ms``;
5. analysis time: ``scripts/build_report.py``'s ``main`` on a run folder of 50
   synthetic trial bags (``ilc_motion.synthetic.write_trial_bag``, 2 s trials), with
   its default workers (one per CPU) and, as the baseline of the same run, ``--workers 1``;
5b. numeric hot paths (best of 3): one plant step (``SliderSimulation.step``, rigid
   and flexible model, with the repeating step force alone and with a varying
   disturbance, µs/step), one MRAS LFFC sample (feed-forward + adaptation,
   µs/sample), and the default design check (``analyze_convergence`` of the printer
   reference, rigid and flexible plant, the default ILC settings, s);
6. last line: ``lockstep/ping-pong ratio: X.XX`` (steps/s over round trips/s).

4, 5 and 5b need no ROS graph and run first; ``--only-offline`` runs just them.
Each part is its module beside this one: ``bench_pingpong`` (1, 1b), ``bench_callback``
(2b), ``bench_lockstep`` (2, 3, 2c, 3c), ``bench_updates`` (4), ``bench_analysis`` (5),
``bench_hot_paths`` (5b); this one prints their lines in the order above.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path

from bench_analysis import bench_analysis
from bench_callback import callback_role, bench_state_callback
from bench_hot_paths import bench_hot_paths
from bench_lockstep import bench_lockstep, print_composed, print_lockstep
from bench_pingpong import pingpong_role, bench_inprocess_pingpong, bench_pingpong
from bench_updates import (bench_constrained_total, bench_constrained_update,
                           bench_ilc_update, bench_law_updates, bench_mimo_update)
from ilc_motion.launcher import DomainLease


def print_offline(args: argparse.Namespace) -> None:
    sizes = [10 ** e for e in range(3, args.ilc_max_exp + 1)]
    rows = bench_ilc_update(sizes)
    print('ILC update pd_type_update (best of repeats):')
    print(f'  {"N":>9} {"no Q [µs]":>11} {"µs/sample":>10} {"Q 100 Hz [µs]":>14} '
          f'{"µs/sample":>10}')
    for row in rows:
        n = int(row['n'])
        print(f'  {n:>9,d} {row["no Q"]:>11,.0f} {row["no Q"] / n:>10.4f} '
              f'{row["Q 100 Hz"]:>14,.0f} {row["Q 100 Hz"] / n:>10.4f}')
    law_rows = bench_law_updates(sizes)
    labels = [k for k in law_rows[0] if k != 'n']
    print('learning-law update (best of repeats; µs per update, µs/sample):')
    print('  ' + f'{"N":>9}' + ''.join(f' {label:>18} {"µs/sample":>9}' for label in labels))
    for row in law_rows:
        n = int(row['n'])
        print('  ' + f'{n:>9,d}' + ''.join(f' {row[label]:>18,.0f} {row[label] / n:>9.3f}'
                                         for label in labels))
    at = {int(row['n']): row for row in law_rows}.get(10_000)
    if at is not None:
        print(f'norm-optimal update N=10000: {at["norm-optimal"] / 1e3:.1f} ms')
        print(f'norm-optimal LTV update N=10000: {at["norm-optimal LTV"] / 1e3:.1f} ms')
    print(f'MIMO norm-optimal update N=10000: {bench_mimo_update() * 1e3:.1f} ms')
    print(f'MIMO gradient update N=10000: {bench_mimo_update(law_name="mimo_gradient") * 1e3:.1f}'
          ' ms')
    print(f'MIMO inverse update N=10000: {bench_mimo_update(law_name="mimo_inverse") * 1e3:.1f}'
          ' ms')
    for n, cost in bench_constrained_update([1_000, 10_000, 100_000]).items():
        print(f'constrained update N={n}: {cost * 1e3:.1f} ms')
    print(f'constrained update, total current N=10000: {bench_constrained_total() * 1e3:.1f} ms')
    with tempfile.TemporaryDirectory(prefix='ilc_bench_analysis_') as tmp:
        a = bench_analysis(Path(tmp), trials=args.analysis_trials,
                           duration_s=args.analysis_duration)
    one = (f'; --workers 1: {a["report_1_s"]:.2f} s' if a['report_1_s'] is not None else '')
    print(f'analysis: build_report.py main on {a["trials"]} synthetic trial bags '
          f'(N = {a["n"]} each), {a["workers"]} workers: {a["report_s"]:.2f} s '
          f'({a["report_s"] / a["trials"] * 1e3:.0f} ms/trial{one}; writing the bags took '
          f'{a["write_s"]:.2f} s)')
    h = bench_hot_paths()
    print(f'plant step: {h["step_rigid_us"]:.1f} µs rigid, {h["step_flexible_us"]:.1f} µs '
          f'flexible; with a varying disturbance {h["step_rigid_varying_us"]:.1f} / '
          f'{h["step_flexible_varying_us"]:.1f} µs; LFFC sample: {h["lffc_us"]:.2f} µs; '
          f'default design check (rigid + flexible): {h["design_s"]:.2f} s')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description='Benchmarks of the lockstep loop: prints one line of figures per benchmark.',
        epilog='\n\n'.join(__doc__.split('\n\n')[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--role', choices=['ping', 'pong', 'inproc', 'callback'],
                        help=argparse.SUPPRESS)
    parser.add_argument('--round-trips', type=int, default=10_000,
                        help='ping-pong round trips (default %(default)s)')
    parser.add_argument('--duration', type=float, default=10.0,
                        help='lockstep trial length [s] (default %(default)s)')
    parser.add_argument('--repeats', type=int, default=2,
                        help='in-process ping-pong runs, the best kept (default %(default)s)')
    parser.add_argument('--pairs', type=int, default=12,
                        help='plain + recorded lockstep trial pairs, separate and composed '
                             "(default %(default)s; with 6 the overhead's 95 %% interval "
                             'was tens of points wide)')
    parser.add_argument('--ilc-max-exp', type=int, default=6,
                        help='ILC update benchmark up to N = 10^E (default %(default)s)')
    parser.add_argument('--analysis-trials', type=int, default=50,
                        help='synthetic trial bags for the analysis benchmark '
                             '(default %(default)s)')
    parser.add_argument('--analysis-duration', type=float, default=2.0,
                        help='length of each synthetic trial [s] (default %(default)s)')
    parser.add_argument('--only-offline', action='store_true',
                        help='only the benchmarks without ROS (ILC update, analysis, hot paths)')
    args = parser.parse_args(argv)
    if args.role == 'callback':
        callback_role(args.duration)
        return 0
    if args.role:
        pingpong_role(args.role, args.round_trips)
        return 0
    dt = 1e-3
    n = int(round(args.duration / dt))
    print(f'machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, '
          f'Python {platform.python_version()}, {platform.platform()}')
    print('load average (1/5/15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    print_offline(args)
    if args.only_offline:
        return 0
    with DomainLease() as lease:
        print(f'ROS_DOMAIN_ID {lease.domain_id}, localhost discovery')
        rate = bench_pingpong(lease.domain_id, args.round_trips)
        print(f'ping-pong (EventsExecutor, JointState, {args.round_trips} round trips): '
              f'{rate:,.0f} round trips/s ({1e6 / rate:.0f} µs each)')
        inproc = max(bench_inprocess_pingpong(lease.domain_id, args.round_trips)
                     for _ in range(args.repeats))
        cb_pd, cb_lffc = bench_state_callback(lease.domain_id, args.duration)
        print(f'pd_controller state callback (in-process, no transport; command publish '
              f'included): {cb_pd:.2f} µs/sample PD/ILC (best of 5 trials), {cb_lffc:.2f} '
              'µs/sample LFFC (1 trial)')
        with tempfile.TemporaryDirectory(prefix='ilc_bench_') as tmp:
            walls = bench_lockstep(lease.domain_id, Path(tmp), args.duration, dt, args.pairs)
        with tempfile.TemporaryDirectory(prefix='ilc_bench_composed_') as tmp:
            composed = bench_lockstep(lease.domain_id, Path(tmp), args.duration, dt,
                                      args.pairs, composed=True)
    steps = n / min(walls['plain'])
    print_lockstep('', f'{args.duration:g} s at 1 kHz, N = {n}', walls, n)
    print_composed(rate, inproc, walls, composed, n, args.duration, args.repeats)
    print(f'lockstep/ping-pong ratio: {steps / rate:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
