#!/usr/bin/env python3
"""Soak test: many default trials in one experiment; nothing lost, no node grows.

Runs the default experiment (scripts/config/default_experiment.yaml: 10 s trials at
1 kHz, N = 10,000) for ``--iterations`` trials (default 100: trials 0 .. 99) through
the orchestrator, and checks / reports:

- counts: every bag holds exactly the trial's samples: N + 1 distinct state stamps
  and N commands (lost = missing samples over all bags, must be 0);
- memory: VmRSS of every node process (and of the orchestrator, which records)
  from /proc/<pid>/status at the first trial, every ``--sample-every`` trials and
  at the end: start, end, max [MiB] and the slope [KiB/trial] of a least-squares
  line through the samples;
- wall time per trial [s]: the lockstep part (trial/start to trial data) and the
  whole trial (bag open to result, incl. the recorder draining): mean, p95, max.

Input: the experiment file (YAML, --config) and --set overrides, as run_experiment.py's.
Output: a table on stdout (memory [MiB], slopes [KiB/trial], wall times [s], lost
samples) and ``soak.json`` in the run folder (the same figures, every VmRSS sample).

Exit codes: 0 when every trial ran, no sample was lost and no node restarted; 1
otherwise (the run failed, a sample lost, a restart; an unreadable --config: a
traceback); 2 bad arguments (argparse, --iterations < 1); 130 when interrupted.

Example:
  make soak                                # 100 trials of 10 s
  make soak ARGS="--iterations 20"
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported; the node processes inherit it

import numpy as np  # noqa: E402
from ilc_motion.orchestrator import (ExperimentConfig, Orchestrator,  # noqa: E402
                                     merge_node_overrides)
from ilc_motion.run_experiment import DEFAULT_CONFIG, _parse_set  # noqa: E402


def vm_rss_kib(pid: int) -> int | None:
    """VmRSS of process ``pid`` [KiB] from /proc/<pid>/status (None if gone)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, ValueError, IndexError):
        return None
    return None


class SoakProbe:
    """``on_event`` hook of the orchestrator: samples memory, times the trials."""

    def __init__(self, trials: int, sample_every: int) -> None:
        self.trials = trials
        self.sample_every = max(1, sample_every)
        self.samples: list[dict[str, Any]] = []   # {'trial': k, 'rss_kib': {name: KiB}}
        self.trial_wall_s: dict[int, float] = {}  # bag open .. result [s]
        self._t_start: dict[int, float] = {}

    def sample(self, k: int, orch: Orchestrator) -> None:
        rss = {name: vm_rss_kib(proc.pid) for name, proc in orch.processes.items()
               if proc.process is not None}
        rss['orchestrator'] = vm_rss_kib(os.getpid())
        self.samples.append({'trial': k, 'rss_kib': rss})

    def __call__(self, event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started':
            self._t_start[k] = time.monotonic()
            if not self.samples:
                self.sample(k, orch)  # start: graph up, first trial just started
        elif event == 'trial_done':
            if k in self._t_start:
                self.trial_wall_s[k] = time.monotonic() - self._t_start[k]
            if (k + 1) % self.sample_every == 0 or k + 1 == self.trials:
                self.sample(k, orch)


def memory_report(samples: list[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per process: start, end, max [MiB], slope [KiB/trial] (least squares)."""
    names = sorted({n for s in samples for n in s['rss_kib']})
    out: dict[str, dict[str, float | None]] = {}
    for name in names:
        pts = [(s['trial'], s['rss_kib'][name]) for s in samples
               if s['rss_kib'].get(name) is not None]
        if not pts:
            continue
        k, rss = np.array(pts, dtype=float).T

        def slope(k: np.ndarray, rss: np.ndarray) -> float | None:
            return float(np.polyfit(k, rss, 1)[0]) if k.size >= 2 and np.ptp(k) > 0 else None
        out[name] = {'start_mib': rss[0] / 1024, 'end_mib': rss[-1] / 1024,
                     'max_mib': float(rss.max()) / 1024,
                     'slope_kib_per_trial': slope(k, rss) or 0.0,
                     # without the first sample (taken in trial 0: buffers still filling)
                     'slope_after_warmup_kib_per_trial': slope(k[1:], rss[1:]),
                     'samples': len(pts)}
    return out


def time_stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {'mean_s': float('nan'), 'p95_s': float('nan'), 'max_s': float('nan'), 'n': 0}
    return {'mean_s': float(a.mean()), 'p95_s': float(np.percentile(a, 95)),
            'max_s': float(a.max()), 'n': int(a.size)}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     epilog=__doc__.split('\n\n', 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--iterations', type=int, default=100, metavar='K',
                        help='trials to run, 0 .. K-1 (default %(default)s)')
    parser.add_argument('--sample-every', type=int, default=10, metavar='J',
                        help='sample VmRSS every J trials (default %(default)s)')
    parser.add_argument('--config', type=Path, default=DEFAULT_CONFIG, metavar='YAML',
                        help='experiment file (default: the default experiment)')
    parser.add_argument('--run-dir', type=Path, default=None, metavar='DIR',
                        help='run folder (default: runs/<YYYYmmdd-HHMMSS>_soak)')
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                        help='override one node parameter (repeatable)')
    parser.add_argument('--composed', action='store_true',
                        help='slider_sim + pd_controller in one process (lockstep_host)')
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.iterations < 1:
        parser.error('--iterations must be >= 1')

    from rich.console import Console
    console = Console(highlight=False, width=120)
    config = ExperimentConfig.from_yaml(args.config)
    config.name, config.iterations, config.tolerance_m = 'soak', args.iterations - 1, 0.0
    config.composed = config.composed or args.composed
    config = merge_node_overrides(config, _parse_set(args.set))
    probe = SoakProbe(args.iterations, args.sample_every)
    orch = Orchestrator(config, run_dir=args.run_dir, console=console, on_event=probe)

    def on_signal(signum: int, _frame: object) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        orch.interrupt(signum)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    t0 = time.monotonic()
    code = 0
    error = None
    try:
        orch.run()
    except KeyboardInterrupt:
        code, error = 130, 'interrupted'
    except Exception as exc:  # report what ran so far
        code, error = 1, f'{type(exc).__name__}: {exc}'
    doc = soak_summary(orch, probe, args.iterations, time.monotonic() - t0, error)
    if orch.run_dir.is_dir():
        (orch.run_dir / 'soak.json').write_text(json.dumps(doc, indent=2))
    print_soak(console, doc, orch.run_dir / 'soak.json')
    c = doc['counts']
    if code == 0 and (c['lost_states'] or c['lost_commands'] or c['bags_exact'] != c['bags']
                      or orch.restarts or c['bags'] != args.iterations):
        code = 1
    return code


def soak_summary(orch: Any, probe: SoakProbe, requested: int, total_s: float,
                 error: str | None) -> dict[str, Any]:
    """soak.json: the bags' counts, memory, wall times [s], restarts, events, max|e| [m]."""
    n = orch.n_samples or 0
    rows = orch.results
    return {
        'trials_requested': requested, 'trials_done': len(rows), 'n_samples': n,
        'total_wall_s': total_s, 'error': error,
        'counts': {
            'bags_exact': sum(1 for r in rows
                              if r.states_distinct == n + 1 and r.commands_recorded == n),
            'bags': len(rows),
            'lost_states': sum(max(0, n + 1 - (r.states_distinct or 0)) for r in rows),
            'lost_commands': sum(max(0, n - (r.commands_recorded or 0)) for r in rows),
            'extra_commands': sum(max(0, (r.commands_recorded or 0) - n) for r in rows),
            'resent_states_recorded': sum((r.states_recorded or 0)
                                          - (r.states_distinct or 0) for r in rows),
            'incomplete_bags': orch.incomplete_bags},
        'memory': memory_report(probe.samples), 'memory_samples': probe.samples,
        'wall_lockstep': time_stats([r.trial_wall_s for r in rows]),
        'wall_trial': time_stats(list(probe.trial_wall_s.values())),
        'restarts': orch.restarts, 'events': orch.events,
        'max_abs_error_m': {'first': rows[0].max_abs_error_m if rows else None,
                            'last': rows[-1].max_abs_error_m if rows else None},
    }


def print_soak(console: Any, doc: dict[str, Any], json_path: Path) -> None:
    """The memory table, the wall times and the bag counts of ``doc`` (soak.json)."""
    from rich.table import Table
    table = Table(title=f'soak: {doc["trials_done"]} of {doc["trials_requested"]} trials, '
                        f'N = {doc["n_samples"]}, {doc["total_wall_s"]:.0f} s')
    for col in ('process', 'RSS start [MiB]', 'end [MiB]', 'max [MiB]', 'slope [KiB/trial]',
                'after warm-up [KiB/trial]'):
        table.add_column(col, justify='right' if col != 'process' else 'left')
    for name, m in doc['memory'].items():
        late = m['slope_after_warmup_kib_per_trial']
        table.add_row(name, f'{m["start_mib"]:.1f}', f'{m["end_mib"]:.1f}',
                      f'{m["max_mib"]:.1f}', f'{m["slope_kib_per_trial"]:+.2f}',
                      '-' if late is None else f'{late:+.2f}')
    console.print(table)
    for label, key in (('lockstep (start .. trial data)', 'wall_lockstep'),
                       ('whole trial (bag open .. result)', 'wall_trial')):
        st = doc[key]
        console.print(f'wall per trial, {label}: mean {st["mean_s"]:.2f} s, '
                      f'p95 {st["p95_s"]:.2f} s, max {st["max_s"]:.2f} s')
    c = doc['counts']
    console.print(f'bags with exactly N + 1 states and N commands: {c["bags_exact"]} of '
                  f'{c["bags"]}; lost states {c["lost_states"]}, lost commands '
                  f'{c["lost_commands"]}, extra commands {c["extra_commands"]}; restarts '
                  f'{doc["restarts"] or "none"}')
    console.print(f'soak.json: {json_path}')
    if doc['error']:
        console.print(f'[red]{doc["error"]}[/]')


if __name__ == '__main__':
    sys.exit(main())
