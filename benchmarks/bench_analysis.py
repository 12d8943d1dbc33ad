"""Benchmark 5 (``make bench``, no ROS): build_report's ``main`` on a run folder of
synthetic trial bags, with its default workers and with one.
"""
from __future__ import annotations

import time
from pathlib import Path

# -- 5. analysis of a 50-iteration run ---------------------------------------------------------


def bench_analysis(work: Path, trials: int = 50, duration_s: float = 2.0,
                   dt: float = 1e-3) -> dict[str, float]:
    """Write a run folder of ``trials`` synthetic bags, time build_report's main [s]."""
    import contextlib
    import io

    import numpy as np
    from ilc_motion.synthetic import write_trial_bag
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=dt, duration_s=duration_s)
    run = work / 'analysis_run'
    t0 = time.perf_counter()
    shape = np.sin(2 * np.pi * ref.t / duration_s)
    du = np.zeros(ref.n)
    for k in range(trials):
        e = 5e-3 * 0.7 ** k * shape
        next_du = du + 1e-2 * 0.7 ** k * shape
        write_trial_bag(run / 'bags' / f'trial_{k:04d}', k, ref.position, ref.position - e,
                        dt, delta_u=du, next_delta_u=next_du, u_fb=207.8 * e,
                        start_ns=1_700_000_000_000_000_000 + k * 10**10)
        du = next_du
    t_write = time.perf_counter() - t0
    from ilc_motion.report import available_cpus
    from ilc_motion.report import main as report_main

    def report_s(workers: int) -> float:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = report_main([str(run), '--out', str(work / f'report_{workers}'),
                                '--workers', str(workers)])
        if code != 0:
            raise RuntimeError(f'build_report failed with exit code {code}')
        return time.perf_counter() - t0
    workers = available_cpus()
    return {'trials': trials, 'n': ref.n, 'write_s': t_write, 'report_s': report_s(workers),
            'workers': workers, 'report_1_s': report_s(1) if workers > 1 else None}
