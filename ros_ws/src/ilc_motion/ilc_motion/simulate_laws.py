#!/usr/bin/env python3
r"""Compare learning laws offline: N ILC iterations of each law on a model, no ROS graph.

    scripts/ros_env.sh python scripts/simulate_laws.py --model-file MODEL.yaml [--dt S]
        [--reference-csv REF.csv | --duration-s S] [--laws norm_optimal,inverse]
        [--iterations 10] [--noise-std-m M --seed K] [--LAW-PARAMETER VALUE ...]
        [--design-model-file OTHER.yaml] [--predict] [--json OUT.json] [--plot OUT.png]

Inputs. MODEL.yaml is a model file (ilc_model.model_file): ``plant:`` (current
[A] -> position [m]) and optional ``controller:`` (e = r - y [m] -> current [A]),
state space (a, b, c, d[, dt]) or transfer function (num, den[, dt]), or a pickle; it
is simulated as the linear loop u = C(r - y) + du, y = G u (no controller: u = du).
A ``rigid_slider:`` + ``pd:`` document runs the project's nonlinear slider loop instead
(Coulomb friction, the 2 N step disturbance, the drive's current limit). --dt [s] is
required when the model file fixes no sample time. The reference is the default
printer profile (trajectory_server's, over --duration-s) or a CSV with a header row
``t,position[,velocity[,acceleration]]`` (s, m, m/s, m/s^2). Each law starts from its
default settings (the learner's parameters, ilc_controller.learner_params); one flag
per learner parameter changes it, with the parameter's name (``--inverse-gain 1.0`` is
``ilc_learner.inverse_gain``; numbers as 1e-6, 2E3 or .5; ``--help`` lists them). The laws'
design model comes from --design-model-file (default: MODEL.yaml), to try a law on
a model that is not the loop's.

Outputs. A table per law: every trial (trial 0 with du = 0 is 'pd', then 'ilc'; the
model_free law's extra excitation trials are marked 'exc'), its max|e| and RMS of e =
r - y [m] (y as measured: with the --noise-std-m noise), and the wall time of the law
[s] (simulating its trials; building it and its updates); --json OUT
writes the same as JSON, --plot OUT.png max|e| per iteration of every law (log scale).
--predict adds the design study's prediction (ilc_controller.design_study: the law on
the linear trial maps of the design model file, friction left out), max|e_k| per
iteration, and its largest relative difference from the loop's max|e| (on an LTI
model file with no noise they agree to rounding).

Exit codes: 0 every law ran; 1 bad input (one line on stderr); 2 some law diverged
(a trial's max|e| above 10x trial 0's, or not finite).

Example:
    scripts/ros_env.sh python scripts/simulate_laws.py --model-file motor.yaml --dt 0.001 \
        --laws norm_optimal,gradient --iterations 5 --gradient-step-fraction 0.9
"""
from __future__ import annotations

import sys

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, NoReturn, Sequence  # noqa: E402

from ilc_motion.law_flags import add_law_flags, law_overrides  # noqa: E402

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 1, 2
PROG = 'simulate_laws'


class BadInput(ValueError):
    """Bad arguments or input files (exit code 1)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # exit 1, one line: 2 means "a law diverged"
        print(f'{PROG}: error: {message}', file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    from ilc_controller.laws import LAWS
    p = _Parser(prog=PROG, description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--model-file', type=Path, required=True, help='the loop (and design) model')
    p.add_argument('--design-model-file', type=Path, help="the laws' design model "
                   '(default: --model-file)')
    p.add_argument('--dt', type=float, help="sample time [s] (default: the model file's)")
    p.add_argument('--reference-csv', type=Path, help='reference CSV (t,position[,...])')
    p.add_argument('--duration-s', type=float, default=10.0,
                   help='length of the default printer profile [s] (default 10)')
    p.add_argument('--laws', default=','.join(LAWS), help=f'comma-separated (default: all: '
                   f'{",".join(LAWS)})')
    p.add_argument('--iterations', type=int, default=10, help='law updates per law (default 10)')
    p.add_argument('--noise-std-m', type=float, default=0.0,
                   help='position measurement noise, standard deviation [m] (default 0)')
    p.add_argument('--seed', type=int, default=0, help='noise seed (trial k: (seed, k))')
    p.add_argument('--predict', action='store_true',
                   help="add the design model's lifted prediction of max|e| per iteration")
    p.add_argument('--json', type=Path, metavar='OUT', help='write the results as JSON')
    p.add_argument('--plot', type=Path, metavar='OUT.png', help='plot max|e| per iteration')
    add_law_flags(p)
    return p


def law_settings(laws: Sequence[str], args: argparse.Namespace) -> dict[str, Any]:
    """Each law's settings: the learner's parameter defaults (its ParamSpecs) with the law
    flags given (``law_flags``: the same names as the parameters).
    """
    from ilc_controller.laws import settings_from_params
    from ilc_controller.learner_params import PARAMETERS
    params = {spec.name: spec.default for spec in PARAMETERS}
    params.update(law_overrides(args))
    try:
        return {law: settings_from_params(law, params) for law in laws}
    except (ValueError, TypeError) as exc:
        raise BadInput(f'law settings: {exc}') from None


def _reference(args: argparse.Namespace, dt: float) -> Any:
    from trajectory_server.profiles import csv_profile, printer_profile
    if args.reference_csv is not None:
        return csv_profile(args.reference_csv, dt)
    return printer_profile(dt, args.duration_s)


def prepare(args: argparse.Namespace) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """(loop, built laws, their settings) for the arguments; BadInput / ValueError."""
    from ilc_controller.laws import LAWS
    from ilc_controller.offline_loop import build_law, load_loop, model_file_dt
    laws = [s.strip() for s in args.laws.split(',') if s.strip()]
    unknown = [s for s in laws if s not in LAWS]
    if not laws or unknown:
        raise BadInput(f'--laws: unknown {unknown} (laws: {",".join(LAWS)})')
    if args.iterations < 0:
        raise BadInput(f'--iterations must be >= 0, got {args.iterations}')
    settings = law_settings(laws, args)
    for path in (args.model_file, args.design_model_file):
        if path is not None and not path.is_file():
            raise BadInput(f'model file {path}: no such file')
    dt = args.dt if args.dt is not None else model_file_dt(args.model_file)
    if dt is None:
        raise BadInput(f'model file {args.model_file} fixes no sample time: give --dt')
    if not (math.isfinite(dt) and dt > 0.0):
        raise BadInput(f'--dt must be finite and > 0, got {dt!r}')
    loop = load_loop(args.model_file, _reference(args, dt), args.noise_std_m, args.seed)
    design = args.design_model_file or args.model_file
    built = {}
    for name in laws:
        t0 = time.perf_counter()
        built[name] = (build_law(name, settings[name], design, dt, loop.current_limit_a),
                       time.perf_counter() - t0)
    return loop, built, settings


def _gap(run: Any, predicted: Any) -> float:
    """Largest |loop − predicted| / predicted of max|e| over the iterations both have."""
    import numpy as np
    loop = run.max_errors()
    both = predicted[:loop.size]
    ok = np.isfinite(both) & np.isfinite(loop[:both.size]) & (both > 0.0)
    return float(np.max(np.abs(loop[:both.size][ok] - both[ok]) / both[ok])) if ok.any() \
        else math.nan


def _table(name: str, run: Any, total_s: float, predicted: Any = None) -> list[str]:
    lines = [f'{name}: {run.excitation_trials} excitation trials, {total_s:.3f} s '
             f'(simulation {run.sim_s:.3f} s, law {total_s - run.sim_s:.3f} s)'
             + (f'  DIVERGED: {run.reason}' if run.diverged else ''),
             '  trial  kind  iteration  max|e| [m]   RMS [m]'
             + ('     predicted [m]' if predicted is not None else '')]
    for t in run.trials:
        kind = 'exc' if t.kind == 'excitation' else t.kind
        row = (f'  {t.trial:5d}  {kind:4s}  {t.iteration:9d}  {t.max_abs_error_m:10.4e}  '
               f'{t.rms_error_m:10.4e}')
        if predicted is not None and t.kind != 'excitation' and t.iteration < predicted.size:
            row += f'  {predicted[t.iteration]:10.4e}'
        lines.append(row)
    if predicted is not None:
        lines.append(f'  prediction vs loop: max|e| differs by at most '
                     f'{100.0 * _gap(run, predicted):.3g} %')
    return lines


def _plot(path: Path, runs: dict[str, Any]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, (run, _) in runs.items():
        ax.semilogy(range(len(run.max_errors())), run.max_errors(), marker='o', label=name)
    ax.set_xlabel('iteration k')
    ax.set_ylabel('max |e| [m]')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _clean(obj: Any) -> Any:
    """``obj`` with every non-finite float as None (strict JSON has no NaN, inf)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _json(args: argparse.Namespace, loop: Any, runs: dict[str, Any],
          settings: dict[str, Any], predictions: dict[str, Any]) -> dict[str, Any]:
    def predicted(name: str) -> Any:
        p = predictions.get(name)
        return None if p is None else [float(x) for x in p]

    return _clean({'model_file': str(args.model_file), 'dt_s': loop.dt, 'samples': loop.n,
            'iterations': args.iterations, 'noise_std_m': args.noise_std_m, 'seed': args.seed,
            'laws': {name: {'settings': dataclasses.asdict(settings[name]),
                            'diverged': run.diverged, 'reason': run.reason,
                            'excitation_trials': run.excitation_trials, 'wall_s': total,
                            'sim_s': run.sim_s, 'law_s': total - run.sim_s,
                            'predicted_max_abs_error_m': predicted(name),
                            'trials': [dataclasses.asdict(t) for t in run.trials]}
                     for name, (run, total) in runs.items()}})


def main(argv: Sequence[str] | None = None) -> int:
    """Run the laws; print the table; exit 0, 1 (bad input) or 2 (a law diverged)."""
    from ilc_controller.offline_loop import predicted_errors, run_iterations
    args = build_parser().parse_args(argv)
    try:
        loop, built, settings = prepare(args)
    except (ValueError, OSError) as exc:
        print(f'{PROG}: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f'{args.model_file}: {loop.n} samples at dt = {loop.dt:g} s, '
          f'{args.iterations} iterations per law')
    runs, predictions = {}, {}
    for name, (law, build_s) in built.items():
        run = run_iterations(law, loop, args.iterations)
        runs[name] = (run, build_s + run.sim_s + run.law_s)
        if args.predict:
            predictions[name] = predicted_errors(name, settings[name], args.design_model_file
                                                 or args.model_file, loop, args.iterations)
        print('\n'.join(_table(name, run, runs[name][1], predictions.get(name))))
    if args.json is not None:
        args.json.write_text(json.dumps(_json(args, loop, runs, settings, predictions),
                                        indent=1, allow_nan=False))
    if args.plot is not None:
        _plot(args.plot, runs)
    diverged = [name for name, (run, _) in runs.items() if run.diverged]
    if diverged:
        print(f'{PROG}: diverged: {", ".join(diverged)}', file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
