"""Benchmark 5b (``make bench``, no ROS): the numeric hot paths: one plant step, one
LFFC sample, the default design check.
"""
from __future__ import annotations

import time

# -- 5b. numeric hot paths -------------------------------------------------------------------


def _best_of(fn, repeats: int = 3) -> float:
    """Best wall time [s] of ``repeats`` calls of ``fn()``."""
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_hot_paths(steps: int = 5000, lffc_samples: int = 20_000) -> dict[str, float]:
    """Per-call costs of the plant step [µs], the LFFC sample [µs] and the default
    design check [s] (see the module docstring, 5b).
    """
    from ilc_controller.convergence import analyze_convergence
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.lffc import MRASFeedforward
    from ilc_model.disturbance import Disturbance, VaryingDisturbance
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant
    from trajectory_server.profiles import printer_profile
    dt = 1e-3
    out: dict[str, float] = {}
    varying = VaryingDisturbance(force_spread_n=1.0, start_spread_s=1.0, noise_std_n=0.5)
    for model in ('rigid', 'flexible'):
        for label, spec in (('', None), ('_varying', varying)):
            sim = SliderSimulation(getattr(LinearFrictionPlant, model)(), dt,
                                   disturbance=Disturbance(), varying=spec)

            def run_steps(sim=sim) -> None:
                sim.reset(0)
                for k in range(steps):
                    sim.step(0.3 if (k // 200) % 2 else -0.3)
            out[f'step_{model}{label}_us'] = _best_of(run_steps) / steps * 1e6
    lffc = MRASFeedforward()
    feedforward, adapt = lffc.feedforward, lffc.adapt

    def run_lffc() -> None:
        for _ in range(lffc_samples):
            adapt(feedforward(0.5, 3.0) * 0.01, dt)
    out['lffc_us'] = _best_of(run_lffc) / lffc_samples * 1e6
    ref = printer_profile(dt=dt)

    def design_check() -> None:
        for model in ('rigid', 'flexible'):
            analyze_convergence(getattr(LinearFrictionPlant, model)(), dt, 207.8, 4.10,
                                ILCSettings(), reference=ref, disturbance=Disturbance(2.0, 8.0))
    out['design_s'] = _best_of(design_check)
    return out
