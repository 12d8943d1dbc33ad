#!/usr/bin/env python3
r"""The tables of the MIMO and the constrained laws (docs/LAWS_MIMO_CONSTRAINED.md), offline.

    scripts/ros_env.sh python scripts/law_tables.py gantry [--coupling 0.07]
        [--coulomb-scale 1.0] [--iterations 5] [--duration-s 10]
    scripts/ros_env.sh python scripts/law_tables.py saturated [--limit-a 2.0]
        [--move-time-s 0.1] [--iterations 8] [--duration-s 4] [--rate-limit-a-per-s 200]

Both run the numpy closed loop (``ilc_controller.closed_loop.simulate_closed_loop``:
the nodes' TrialController against the plant simulator, Coulomb friction and the 2 N
step disturbance included, no measurement noise) and print a markdown table.

gantry: the XY gantry of scripts/config/gantry_xy.yaml (X 0.9 kg, Y the Table-1 slider,
their PDs) with the force coupling [[0, c], [c, 0]] (a frame out of square by asin c) and
Coulomb friction times --coulomb-scale; laws: decoupled pd_type (the gantry's gains),
decoupled norm_optimal (one LTI model per joint), mimo_norm_optimal, mimo_gradient and
mimo_inverse at gains 0.5 and 1 (the coupled LTI model,
``ilc_model.mimo_model.coupled_closed_loop``); max|e| per joint and iteration.

saturated: the Table-1 slider with its PD on the printer profile with moves of
--move-time-s (more current than the drive's --limit-a, which the simulator enforces);
laws: norm_optimal projected onto the limit (the other laws' clip), constrained with the limit
on the feed-forward as a QP constraint, constrained with the limit on the total current
(feed-forward + PD's predicted reply: ``ilc_model.loop.FeedbackLoop``), and that with a
rate limit too (--rate-limit-a-per-s); max|e|, RMS of e, the peak feed-forward and the
peak commanded current (feed-forward + PD, before the drive's saturation) per iteration.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

GANTRY_PD = ((623.3, 12.84), (207.8, 4.10))     # (Kp [A/m], Kd [A·s/m]) of X, Y
GANTRY_KD_S = (0.0123, 0.0128)                  # pd_type learning gains of X, Y
SLIDER_PD = (207.8, 4.10)


def _gantry(coupling: float, coulomb_scale: float, dt: float) -> tuple[Any, list[Any]]:
    from ilc_model.disturbance import Disturbance
    from ilc_model.multi_axis import MultiAxisSimulation
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant, RigidParams
    base = RigidParams()
    x = dataclasses.replace(base, mass_kg=0.9, viscous_friction_ns_per_m=6.0,
                            coulomb_friction_n=1.0 * coulomb_scale)
    y = dataclasses.replace(base, coulomb_friction_n=base.coulomb_friction_n * coulomb_scale)
    plants = [LinearFrictionPlant.rigid(x), LinearFrictionPlant.rigid(y)]
    sims = [SliderSimulation(p, dt, disturbance=Disturbance(), joint_index=j)
            for j, p in enumerate(plants)]
    return MultiAxisSimulation(sims, ['gantry_x', 'gantry_y'],
                               [0.0, coupling, coupling, 0.0]), plants


def _gantry_reference(dt: float, duration_s: float) -> Any:
    """X: the printer profile (0.1 m); Y: 0.05 m, the same timing, 0.25 s later."""
    from trajectory_server.profiles import printer_profile
    rx = printer_profile(dt=dt, duration_s=duration_s)
    ry = printer_profile(dt=dt, duration_s=duration_s, stroke_m=0.05)
    lag = int(round(0.25 / dt))

    def late(a: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros(lag), a[:-lag]])
    return SimpleNamespace(dt=dt, position=np.vstack([rx.position, late(ry.position)]),
                           velocity=np.vstack([rx.velocity, late(ry.velocity)]),
                           acceleration=np.vstack([rx.acceleration, late(ry.acceleration)]))


def gantry_table(coupling: float, coulomb_scale: float, iterations: int,
                 duration_s: float, dt: float = 1e-3) -> list[str]:
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.joint_laws import JointLaws
    from ilc_controller.laws import (MimoGradientSettings, MimoInverseSettings,
                                     MimoNormOptimalSettings, NormOptimalSettings, make_law)
    from ilc_controller.pd import PDController
    from ilc_model.mimo_model import coupled_closed_loop
    from ilc_model.pd_loop import closed_loop_lti
    sim, plants = _gantry(coupling, coulomb_scale, dt)
    ref = _gantry_reference(dt, duration_s)
    names = list(sim.joint_names)
    pds = [PDController(kp, kd) for kp, kd in GANTRY_PD]
    laws: dict[str, Any] = {
        'pd_type (decoupled)': JointLaws([make_law('pd_type', ILCSettings(kd_s=kd), None, dt)
                                          for kd in GANTRY_KD_S], names),
        'norm_optimal (decoupled)': JointLaws(
            [make_law('norm_optimal', NormOptimalSettings(), closed_loop_lti(p, dt, kp, kd), dt)
             for p, (kp, kd) in zip(plants, GANTRY_PD)], names),
        'mimo_norm_optimal': make_law(
            'mimo_norm_optimal', MimoNormOptimalSettings(),
            coupled_closed_loop(sim, [g[0] for g in GANTRY_PD], [g[1] for g in GANTRY_PD]), dt),
        'mimo_gradient': make_law(
            'mimo_gradient', MimoGradientSettings(),
            coupled_closed_loop(sim, [g[0] for g in GANTRY_PD], [g[1] for g in GANTRY_PD]), dt),
    }
    for gain in (MimoInverseSettings.gain, 1.0):
        laws[f'mimo_inverse (gain {gain:g})'] = make_law(
            'mimo_inverse', MimoInverseSettings(gain=gain),
            coupled_closed_loop(sim, [g[0] for g in GANTRY_PD], [g[1] for g in GANTRY_PD]), dt)
    rows = {}
    for label, law in laws.items():
        du = np.zeros_like(ref.position)
        errs = []
        for k in range(iterations + 1):
            sig = simulate_closed_loop(sim, ref, pds, du, trial=k, joint_names=names)
            errs.append(np.max(np.abs(sig['e']), axis=1))
            if k < iterations:
                t0 = time.perf_counter()
                du = law.update(du, sig)
                print(f'  {label}: update {k + 1} took {time.perf_counter() - t0:.3f} s',
                      file=sys.stderr)
        rows[label] = errs
    head = ['law', 'joint'] + [f'k={k}' for k in range(iterations + 1)]
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for label, errs in rows.items():
        for j, name in enumerate(names):
            out.append(f'| {label} | {name} | ' + ' | '.join(f'{e[j]:.2e}' for e in errs) + ' |')
    return out


def saturated_table(limit_a: float, move_time_s: float, iterations: int,
                    duration_s: float, rate_limit: float, dt: float = 1e-3) -> list[str]:
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.laws import ConstrainedILC, ConstrainedSettings, NormOptimalILC, \
        NormOptimalSettings
    from ilc_controller.pd import PDController
    from ilc_model.disturbance import Disturbance
    from ilc_model.loop import FeedbackLoop
    from ilc_model.pd_loop import closed_loop_lti, sampled_closed_loop
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant
    from trajectory_server.profiles import printer_profile
    plant = LinearFrictionPlant.rigid()
    sim = SliderSimulation(plant, dt, disturbance=Disturbance(), current_limit_a=limit_a)
    ref = printer_profile(dt=dt, duration_s=duration_s, move_time_s=move_time_s)
    pd = PDController(*SLIDER_PD)
    model = closed_loop_lti(plant, dt, *SLIDER_PD)
    loop = FeedbackLoop.from_pd_loop(sampled_closed_loop(plant, dt, *SLIDER_PD))
    laws = {
        'norm_optimal, clipped': NormOptimalILC(NormOptimalSettings(), model, dt, limit_a),
        'constrained, feed-forward limit': ConstrainedILC(ConstrainedSettings(), model, dt,
                                                          limit_a),
        'constrained, total-current limit': ConstrainedILC(ConstrainedSettings(), loop, dt,
                                                           limit_a),
        'constrained, total-current and rate limit': ConstrainedILC(
            ConstrainedSettings(rate_limit_a_per_s=rate_limit), loop, dt, limit_a),
    }
    out = ['| law | k | max abs e [m] | RMS e [m] | peak commanded current [A] | '
           'peak feed-forward [A] | update [s] |', '|---|---|---|---|---|---|---|']
    for label, law in laws.items():
        du = np.zeros(ref.n)
        for k in range(iterations + 1):
            sig = simulate_closed_loop(sim, ref, pd, du, trial=k)
            e = sig['e']
            cost = ''
            peak_ff = float(np.max(np.abs(du)))
            peak_u = float(np.max(np.abs(sig['u'])))
            if k < iterations:
                t0 = time.perf_counter()
                du = law.update(du, sig)
                cost = f'{time.perf_counter() - t0:.3f}'
            out.append(f'| {label} | {k} | {np.max(np.abs(e)):.3e} | '
                       f'{np.sqrt(np.mean(e ** 2)):.3e} | {peak_u:.3f} | {peak_ff:.3f} | {cost} |')
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split('\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Input: none but the options (the plants and references are built in).\n'
               'Output: a markdown table on stdout, no files: gantry, max|e| [m] per joint,\n'
               'law and iteration; saturated, max|e| and RMS of e [m], peak feed-forward and\n'
               'commanded current [A], update time [s]. Exit codes: 0 printed, 2 bad\n'
               'arguments. Example: scripts/ros_env.sh python scripts/law_tables.py gantry '
               '--iterations 3')
    sub = p.add_subparsers(dest='case', required=True)
    g = sub.add_parser('gantry', help='coupled XY gantry: decoupled vs MIMO laws')
    g.add_argument('--coupling', type=float, default=0.07)
    g.add_argument('--coulomb-scale', type=float, default=1.0)
    g.add_argument('--iterations', type=int, default=5)
    g.add_argument('--duration-s', type=float, default=10.0)
    s = sub.add_parser('saturated', help='a move beyond the current limit: clip vs QP')
    s.add_argument('--limit-a', type=float, default=2.0)
    s.add_argument('--move-time-s', type=float, default=0.1)
    s.add_argument('--iterations', type=int, default=8)
    s.add_argument('--duration-s', type=float, default=4.0)
    s.add_argument('--rate-limit-a-per-s', type=float, default=200.0)
    args = p.parse_args(argv)
    if args.case == 'gantry':
        lines = gantry_table(args.coupling, args.coulomb_scale, args.iterations, args.duration_s)
    else:
        lines = saturated_table(args.limit_a, args.move_time_s, args.iterations,
                                args.duration_s, args.rate_limit_a_per_s)
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
