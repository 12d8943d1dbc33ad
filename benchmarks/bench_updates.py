"""Benchmarks 4, 4b and 4c (``make bench``, no ROS): the ILC update and the other
learning laws against the trial length N, the MIMO and the constrained laws.
"""
from __future__ import annotations

import time

# -- 4. ILC update against N ------------------------------------------------------------------


def bench_ilc_update(sizes: list[int], dt: float = 1e-3,
                     min_time_s: float = 0.3) -> list[dict[str, float]]:
    """Best-of time [µs] of one ``pd_type_update`` per N, without / with a 100 Hz
    Q-filter (order 2). Each size repeats until ``min_time_s`` (at least 3 runs).
    """
    import numpy as np
    from ilc_controller.ilc import ILCSettings, pd_type_update
    rng = np.random.default_rng(0)
    variants = {'no Q': ILCSettings(), 'Q 100 Hz': ILCSettings(q_cutoff_hz=100.0)}
    out = []
    for n in sizes:
        du = rng.standard_normal(n) * 1e-2
        sig = rng.standard_normal(n) * 1e-2
        row: dict[str, float] = {'n': n}
        for label, settings in variants.items():
            pd_type_update(du, sig, dt, settings)  # warm-up (imports, caches)
            times = []
            t_end = time.perf_counter() + min_time_s
            while len(times) < 3 or time.perf_counter() < t_end:
                t0 = time.perf_counter()
                pd_type_update(du, sig, dt, settings)
                times.append(time.perf_counter() - t0)
                if len(times) >= 1000:
                    break
            row[label] = min(times) * 1e6
        out.append(row)
    return out


# -- 4b. the other learning laws against N --------------------------------------------------

def bench_law_updates(sizes: list[int], dt: float = 1e-3, min_time_s: float = 0.3,
                      max_repeats: int = 20) -> list[dict[str, float]]:
    """Best-of time [µs] of one ``update`` per law and N (``ilc_controller.laws``,
    Table-1 rigid plant with the default PD, default settings): norm-optimal with the
    LTI model and with the LTV model (its per-trial rebuild from the trial's v
    included), gradient (β cached after the first update), inverse. One warm-up
    update per law and size (precomputations, caches), then repeats until
    ``min_time_s`` (at least 1 run; at most ``max_repeats``).
    """
    import numpy as np
    from ilc_controller.laws import (
        GradientSettings,
        InverseSettings,
        NormOptimalSettings,
        default_model,
        make_law,
    )
    from ilc_model.pd_loop import closed_loop_lti
    from ilc_model.slider import LinearFrictionPlant
    plant = LinearFrictionPlant.rigid()
    lti = closed_loop_lti(plant, dt, 207.8, 4.10)
    ltv = default_model('norm_optimal', plant, dt, 207.8, 4.10)
    laws = {
        'norm-optimal': make_law('norm_optimal', NormOptimalSettings(), lti, dt),
        'norm-optimal LTV': make_law('norm_optimal', NormOptimalSettings(), ltv, dt),
        'gradient': make_law('gradient', GradientSettings(), lti, dt),
        'inverse': make_law('inverse', InverseSettings(), lti, dt),
    }
    rng = np.random.default_rng(0)
    out = []
    for n in sizes:
        t = np.arange(n) * dt
        trial = {'e': 1e-4 * rng.standard_normal(n),
                 'v': 0.05 * np.sin(2 * np.pi * t) * (np.sin(2 * np.pi * 0.5 * t) > 0)}
        du = 1e-2 * rng.standard_normal(n)
        row: dict[str, float] = {'n': n}
        for label, law in laws.items():
            law.update(du, trial)  # warm-up (stationary Riccati, β, impulse responses)
            times = []
            t_end = time.perf_counter() + min_time_s
            while not times or (time.perf_counter() < t_end and len(times) < max_repeats):
                t0 = time.perf_counter()
                law.update(du, trial)
                times.append(time.perf_counter() - t0)
            row[label] = min(times) * 1e6
        out.append(row)
    return out


# -- 4c. the MIMO and the constrained laws ----------------------------------------------------

def bench_mimo_update(n: int = 10_000, dt: float = 1e-3, repeats: int = 5,
                      law_name: str = 'mimo_norm_optimal') -> float:
    """Best-of time [s] of one ``law_name`` update (``mimo_norm_optimal``,
    ``mimo_gradient`` or ``mimo_inverse``) for the two coupled joints of the gantry
    (7 % coupling, its PDs) at N samples; one warm-up update (the gains, the norm).
    """
    import numpy as np
    from ilc_controller.laws import LAW_SETTINGS, make_law
    from ilc_model.mimo_model import coupled_closed_loop
    from ilc_model.multi_axis import MultiAxisSimulation
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant
    sims = [SliderSimulation(LinearFrictionPlant.rigid(), dt, joint_index=j) for j in (0, 1)]
    sim = MultiAxisSimulation(sims, ['x', 'y'], [0.0, 0.07, 0.07, 0.0])
    law = make_law(law_name, LAW_SETTINGS[law_name](),
                   coupled_closed_loop(sim, [623.3, 207.8], [12.84, 4.10]), dt)
    rng = np.random.default_rng(0)
    trial = {'e': 1e-4 * rng.standard_normal((2, n))}
    du = 1e-2 * rng.standard_normal((2, n))
    law.update(du, trial)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        law.update(du, trial)
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_constrained_update(sizes: list[int], dt: float = 1e-3) -> dict[int, float]:
    """Time [s] of a warm ``constrained`` update per N (Table-1 rigid loop, LTI): the
    first update (OSQP set-up) on a move that needs more than the 1 A limit, then the
    timed one on the error the model predicts for it (warm-started; best of 2).
    """
    import numpy as np
    from ilc_controller.laws import ConstrainedSettings, make_law
    from ilc_model.pd_loop import closed_loop_lti
    from ilc_model.slider import LinearFrictionPlant
    model = closed_loop_lti(LinearFrictionPlant.rigid(), dt, 207.8, 4.10)
    out = {}
    for n in sizes:
        t = np.arange(n)
        e = 2e-3 * np.sin(2 * np.pi * t / 1000.0)
        law = make_law('constrained', ConstrainedSettings(rate_limit_a_per_s=500.0), model, dt,
                       1.0)
        du = law.update(np.zeros(n), {'e': e})
        trial = {'e': e - model.forward(du)}
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            law.update(du, trial)
            times.append(time.perf_counter() - t0)
        out[n] = min(times)
    return out


def bench_constrained_total(n: int = 10_000, dt: float = 1e-3, limit_a: float = 3.0) -> float:
    """Time [s] of the second ``constrained`` update with the limit on the total current
    u_ff + u_fb (the Table-1 PD loop, ``FeedbackLoop``): printer moves of 0.1 s over N
    samples, which need more than ``limit_a``, run on the linear loop (no clip).
    """
    import numpy as np
    from ilc_controller.laws import ConstrainedSettings, make_law
    from ilc_model.loop import FeedbackLoop
    from ilc_model.pd_loop import sampled_closed_loop
    from ilc_model.slider import LinearFrictionPlant
    from trajectory_server.profiles import printer_profile
    loop = FeedbackLoop.from_pd_loop(sampled_closed_loop(LinearFrictionPlant.rigid(), dt,
                                                         207.8, 4.10))
    r = printer_profile(dt=dt, duration_s=n * dt, move_time_s=0.1).position
    free = loop.free(r)
    law = make_law('constrained', ConstrainedSettings(), loop, dt, limit_a)
    du = law.update(np.zeros(n), loop.trial(r, np.zeros(n), free))
    trial = loop.trial(r, du, free)
    t0 = time.perf_counter()
    law.update(du, trial)
    return time.perf_counter() - t0
