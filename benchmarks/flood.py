#!/usr/bin/env python3
"""A foreign flood against the quiet run: the same experiment twice, the second with
:class:`ilc_motion.flood.FloodProcess` (a foreign process: untagged messages at
``--rate-hz`` on every input topic of the graph, from trial 1's start for
``--flood-s`` seconds). With ``--dds-partition NAME`` both runs keep their data in that
DDS partition (:mod:`ilc_motion.dds_partition`) and the flood stays outside it (with
``--flood-inside``: joins it, as a foreign node that copies the partition would).
Prints each trial's lockstep wall time and max|e| of both runs, the reruns and events
of the flooded one, and the flood's view of the graph's readers. Exit 0 when every figure is
identical, nothing was rerun and no trial took more than ``--max-ratio`` times the
quiet run's; 1 otherwise. Not a test: a measurement on a shared machine (say the
load).

    scripts/ros_env.sh python benchmarks/flood.py [--flood-s 60] [--rate-hz 1000]
        [--iterations 4] [--composed] [--dds-partition NAME [--flood-inside]]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def run(config: Any, run_dir: Path, flood_s: float, rate_hz: float,
        inside: bool = False) -> dict[str, Any]:
    """One run (``flood_s`` 0: quiet); results, events, reruns, the flood's rate and its
    readers (``inside``: the flood joins the run's DDS partition, if it has one).
    """
    from rich.console import Console

    from ilc_motion.flood import FloodProcess
    from ilc_motion.orchestrator import Orchestrator
    state: dict[str, Any] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if flood_s <= 0:
            return
        if event == 'trial_started' and k == 0 and 'flood' not in state:   # it matches meanwhile
            skip = ('slider/state', 'slider/command') if config.composed else ()
            outside = bool(config.dds_partition) and not inside
            state['flood'] = FloodProcess(orch._lease.domain_id, rate_hz, skip,
                                          match_timeout_s=0.0 if outside else 15.0,
                                          in_partition=inside, require_match=not outside)
        elif event == 'trial_started' and k == 1 and 'until' not in state:
            state['flood'].start()
            state['until'] = time.monotonic() + flood_s
        elif event == 'trial_done' and 'until' in state and time.monotonic() >= state['until']:
            state['flood'].stop()

    orch = Orchestrator(config, run_dir=run_dir, console=Console(quiet=True),
                        on_event=on_event)
    try:
        orch.run()
    finally:
        if 'flood' in state:
            state['flood'].close()
    flood = state.get('flood')
    return {'rows': orch.results, 'events': orch.events, 'reruns': orch.trial_reruns,
            'flood_hz': flood.achieved_hz() if flood else {},
            'flood_s': flood.span_s if flood else 0.0,
            'readers': flood.readers if flood else {},
            'flood_cpu_s': flood.cpu_s if flood else 0.0}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="A foreign flood against the quiet run: prints each trial's wall time "
                    '[s] and max|e| [m] in both runs.',
        epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--flood-s', type=float, default=60.0)
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--iterations', type=int, default=4, help='ILC trials after trial 0')
    parser.add_argument('--max-ratio', type=float, default=2.0)
    parser.add_argument('--composed', action='store_true')
    parser.add_argument('--dds-partition', default='', metavar='NAME',
                        help='both runs in this DDS partition, the flood outside it')
    parser.add_argument('--flood-inside', action='store_true',
                        help='the flood joins the partition too')
    args = parser.parse_args(argv)
    from ilc_motion.orchestrator import ExperimentConfig
    from ilc_motion.run_experiment import DEFAULT_CONFIG
    config = ExperimentConfig.from_yaml(DEFAULT_CONFIG)
    config.name, config.iterations, config.tolerance_m = 'flood', args.iterations, 0.0
    config.composed = config.composed or args.composed
    config.design_check = 'off'
    config.dds_partition = args.dds_partition
    with tempfile.TemporaryDirectory(prefix='flood-') as tmp:
        quiet = run(config, Path(tmp) / 'quiet', 0.0, args.rate_hz)
        flooded = run(config, Path(tmp) / 'flooded', args.flood_s, args.rate_hz,
                      args.flood_inside)
    rates = ', '.join(f'{t} {hz:.0f}' for t, hz in flooded['flood_hz'].items())
    print(f'load average {os.getloadavg()[0]:.1f}; flood for {flooded["flood_s"]:.1f} s '
          f'(its own CPU: {flooded["flood_cpu_s"]:.1f} s), messages/s sent: {rates}')
    print('readers on the graph / matched with the flood: ' + ', '.join(
        f'{t} {g}/{m}' for t, (g, m) in flooded['readers'].items()))
    print(' k   quiet [s]  flooded [s]  ratio   max|e| quiet [m]      max|e| flooded [m]')
    ok = not flooded['reruns'] and not flooded['events'] and \
        len(quiet['rows']) == len(flooded['rows'])
    for q, f in zip(quiet['rows'], flooded['rows']):
        ratio = f.trial_wall_s / q.trial_wall_s
        same = q.max_abs_error_m == f.max_abs_error_m
        ok = ok and same and ratio <= args.max_ratio
        print(f'{q.k:2d}  {q.trial_wall_s:9.2f}  {f.trial_wall_s:11.2f}  {ratio:5.2f}   '
              f'{q.max_abs_error_m!r:20}  {f.max_abs_error_m!r:20}{"" if same else "  DIFFERS"}')
    print(f'reruns {flooded["reruns"] or "none"}; events '
          f'{[e["event"] for e in flooded["events"]] or "none"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
