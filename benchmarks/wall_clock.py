#!/usr/bin/env python3
"""Wall-clock mode against lockstep: per sample rate, the command miss rate and the
state-to-command latency of the wall-clock trials (slider_sim ``clock_mode:
wall_clock``), and the ILC learning curve of both modes (iterations to 2e-4 m, the
floor). Not a test: a measurement on a shared machine (say the load).

Each run is ``scripts/run_experiment.py --iterations K --no-report`` with
``--set shared.dt_s=DT`` and, for wall-clock, ``--set slider_sim.clock_mode=wall_clock
--set ilc_learner.max_command_miss_fraction=1`` (the learner learns from every trial,
so the curve shows what the misses do; the trials the default 1 % threshold would
refuse are counted in the table).

    scripts/ros_env.sh python benchmarks/wall_clock.py [--iterations 10] [--dt 0.001 0.002 0.004]
        [--composed]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_M = 2e-4


def run(dt: float, mode: str, iterations: int, run_dir: Path,
        composed: bool = False) -> tuple[list[float], list]:
    """One experiment; returns max|e| per trial [m] and the bags' command timings."""
    from ilc_motion.bags import read_command_timing, trial_bags
    cmd = [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'),
           '--iterations', str(iterations), '--no-report', '--run-dir', str(run_dir),
           '--set', f'shared.dt_s={dt}'] + (['--composed'] if composed else [])
    if mode == 'wall_clock':
        cmd += ['--set', 'slider_sim.clock_mode=wall_clock',
                '--set', 'ilc_learner.max_command_miss_fraction=1.0']
    log = run_dir.parent / f'{run_dir.name}.log'
    with open(log, 'w') as out:
        rc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT).returncode
    summary = run_dir / 'summary.json'
    if not summary.exists():
        raise RuntimeError(f'{mode} dt {dt}: run failed (exit {rc}), see {log}')
    trials = json.loads(summary.read_text())['trials']
    errors = [float(t['max_abs_error_m']) for t in trials]
    timings = []
    for bag in trial_bags(run_dir):
        timings.extend(read_command_timing(bag).values())
    return errors, timings


def curve(errors: list[float]) -> tuple[str, float]:
    """(first trial with max|e| <= 2e-4 m or '-', the floor: min over the trials)."""
    hit = next((k for k, e in enumerate(errors) if e <= TARGET_M), None)
    return ('-' if hit is None else str(hit)), min(errors)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--iterations', type=int, default=10)
    ap.add_argument('--dt', type=float, nargs='+', default=[0.001, 0.002, 0.004])
    ap.add_argument('--work', type=Path, default=None, help='folder of the runs')
    ap.add_argument('--composed', action='store_true',
                    help='slider_sim and pd_controller in one process (lockstep_host)')
    args = ap.parse_args()
    from ilc_motion_common.command_timing import DEFAULT_MAX_MISS_FRACTION, timing_refusal
    work = args.work or Path(tempfile.mkdtemp(prefix='wall_clock_bench_'))
    work.mkdir(parents=True, exist_ok=True)
    print(f'load before: {os.getloadavg()[0]:.2f} (1 min); runs in {work}', flush=True)
    rows = []
    for dt in args.dt:
        lock, _ = run(dt, 'lockstep', args.iterations, work / f'lockstep_{dt:g}', args.composed)
        wall, timing = run(dt, 'wall_clock', args.iterations, work / f'wall_{dt:g}',
                           args.composed)
        n = sum(t.samples for t in timing)
        late = sum(t.commands_late for t in timing)
        missing = sum(t.commands_missing for t in timing)
        refused = sum(timing_refusal(t, DEFAULT_MAX_MISS_FRACTION) is not None
                      for t in timing)

        def worst(field: str, timing=timing) -> float:
            values = [getattr(t, field) for t in timing if math.isfinite(getattr(t, field))]
            return max(values) if values else math.nan

        def median(field: str, timing=timing) -> float:
            values = sorted(getattr(t, field) for t in timing)
            return values[len(values) // 2] if values else math.nan

        rows.append((dt, late / n if n else math.nan, missing / n if n else math.nan,
                     median('latency_p50_s'), worst('latency_p99_s'), worst('latency_max_s'),
                     refused, len(timing), curve(lock), curve(wall)))
        print(f'dt {dt:g} s done; load {os.getloadavg()[0]:.2f}', flush=True)
    print(f'\nload after: {os.getloadavg()[0]:.2f} (1 min)')
    print('| rate | late | missing | latency p50 | p99 (worst trial) | max | trials over 1 % '
          '| lockstep: to 2e-4 m, floor | wall-clock: to 2e-4 m, floor |')
    print('|---|---|---|---|---|---|---|---|---|')
    for dt, late, miss, p50, p99, peak, refused, trials, (lk, lf), (wk, wf) in rows:
        print(f'| {1 / dt:.0f} Hz | {100 * late:.2f} % | {100 * miss:.2f} % | '
              f'{p50 * 1e3:.2f} ms | {p99 * 1e3:.2f} ms | {peak * 1e3:.1f} ms | '
              f'{refused} of {trials} | trial {lk}, {lf:.3e} m | trial {wk}, {wf:.3e} m |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
