#!/usr/bin/env python3
"""The JTC-mode figure: trajectory_server + jtc_sim (wall clock) + jtc_learner,
one axis, default reference; prints max|e| per trial (trial 0 = PD alone) and the
/joint_states spacing the learner saw. Not a test: a measurement (say the load).

    scripts/ros_env.sh python benchmarks/jtc_learning.py [--iterations 8] [--dt 0.001]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from ilc_motion.launcher import DomainLease, NodeProcess, NodeSpec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--iterations', type=int, default=8)
    ap.add_argument('--dt', type=float, default=0.001, help='sample time [s]')
    ap.add_argument('--duration', type=float, default=10.0, help='reference duration [s]')
    ap.add_argument('--thread-priority', type=int, default=0,
                    help="jtc_sim's thread_priority (SCHED_FIFO, as controller_manager's)")
    ap.add_argument('--max-gap', type=float, default=0.02, help="jtc_learner's max_gap_s [s]")
    args = ap.parse_args()
    from ilc_controller.metrics import trial_metrics
    from ilc_controller.trial_store import TrialStore
    work = Path(tempfile.mkdtemp(prefix='jtc_bench_'))
    store_dir = work / 'store'
    with DomainLease() as lease:
        procs = [NodeProcess(NodeSpec(pkg, exe, exe, parameters=params), lease.domain_id,
                             work / 'logs').start()
                 for pkg, exe, params in (
                     ('trajectory_server', 'trajectory_server',
                      {'dt_s': args.dt, 'duration_s': args.duration}),
                     ('slider_sim', 'jtc_sim', {'dt_s': args.dt,
                                                'thread_priority': args.thread_priority}),
                     ('ilc_controller', 'jtc_learner',
                      {'iterations': args.iterations, 'storage_dir': str(store_dir),
                       'max_gap_s': args.max_gap, 'wait_s': 5.0}))]
        t0 = time.monotonic()
        limit = 60.0 + (args.iterations + 1) * (args.duration + 5.0) * 3
        try:
            while time.monotonic() - t0 < limit:
                log = procs[2].log_text()
                if 'giving up' in log or len(TrialStore(store_dir).indices()) > args.iterations:
                    break
                time.sleep(0.5)
        finally:
            for p in reversed(procs):
                p.stop()
    store = TrialStore(store_dir)
    print(f'dt {args.dt} s, reference {args.duration} s, logs in {work / "logs"}')
    print('trial | max|e| [m] | rms [m]')
    for k in store.indices():
        trial = store.load(k)
        m = trial_metrics(trial['r'], trial['y'])
        print(f'{k:5d} | {m.max_abs_error_m:.3e} | {m.rms_error_m:.3e}')
    for line in procs[2].log_text().splitlines():
        if 'joint_states:' in line or 'refused' in line:
            print(line.split('[jtc_learner]: ')[-1])
    for line in procs[1].log_text().splitlines():
        if 'trajectory done' in line:
            print(line.split('[jtc_sim]: ')[-1])
    return 0


if __name__ == '__main__':
    sys.exit(main())
