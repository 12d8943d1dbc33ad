#!/usr/bin/env python3
r"""Robustness study of the learning laws over perturbed plant models.

The laws are designed on the study's nominal model and their lifted convergence
(ilc_controller.convergence.analyze_law) is analysed on each of M perturbed models.

Input: a YAML study file (ilc_controller/robustness.py gives the full format):

  model:                     # a model document (ilc_controller/model_file.py):
    plant: {num: [...], den: [...]}        # plant (a, b, c, d or num, den[, dt]),
    controller: {num: [...], den: [...]}   # optional controller; or rigid_slider + pd
  perturb:                   # dotted key path into model -> distribution
    plant.num.0: {relative: 0.2}           # uniform within +-20 % of the nominal value
    plant.den.1: {uniform: [lo, hi]}       # or {normal: [mean, std]}
  samples: 200               # M (default 100)
  seed: 1                    # sample i uses numpy default_rng([seed, i]) (default 0)
  dt: 0.001                  # trial sample time [s] (or --dt)
  settings:                  # optional: a law's settings fields (default: its defaults)
    model_free: {step_size: 25.0}

Output: a table per law (nominal verdict, share of models where it converges / is
monotonic, worst rho and sigma of the lifted iteration with the sample index), the
worst cases' parameters, models that failed to build (e.g. an unstable closed loop)
and analyses that failed, with reasons; --json writes every sample's figures.

Exit codes: 0 every law converges on every model; 2 some law diverges on some model
(or a model could not be built or analysed: the table says which); 1 bad input (one
line naming the file and key) or a usage error (an unknown option, a missing --study).

Example:
  scripts/ros_env.sh python scripts/robustness_study.py \
      --study scripts/config/studies/robustness_example.yaml --workers 2 --json study.json
  # on a dask cluster instead of the local process pool (e.g. started with
  # `dask scheduler --host 127.0.0.1` and `dask worker tcp://127.0.0.1:8786`):
  scripts/ros_env.sh python scripts/robustness_study.py \
      --study scripts/config/studies/robustness_example.yaml --scheduler tcp://127.0.0.1:8786
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, NoReturn, Sequence

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported (here and in every worker process)

from ilc_controller.laws import LAWS  # noqa: E402
from ilc_controller.robustness import StudyError, load_study, run_study  # noqa: E402
from ilc_motion.law_flags import add_law_flags, law_overrides  # noqa: E402

EXIT_OK, EXIT_ERROR, EXIT_DIVERGES = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # exit 1, one line: 2 means "a law diverges"
        self.print_usage(sys.stderr)
        print(f'{self.prog}: error: {message}', file=sys.stderr)
        raise SystemExit(EXIT_ERROR)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog='robustness_study.py', description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--study', required=True, type=Path, help='the study file (YAML)')
    parser.add_argument('--dt', type=float, help="trial sample time [s] (default: the file's dt)")
    parser.add_argument('--laws', nargs='+', choices=LAWS, default=list(LAWS), metavar='LAW',
                        help=f'laws to study, of {", ".join(LAWS)} (default: all)')
    parser.add_argument('--samples', type=int, help="M perturbed models (default: the file's)")
    parser.add_argument('--seed', type=int, help="random seed (default: the file's)")
    parser.add_argument('--n-lift', type=int, default=200,
                        help='lifted horizon [samples] (default 200)')
    parser.add_argument('--workers', type=int,
                        help='local worker processes (default: the number of CPUs; 1 = this '
                             'process)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='dask scheduler address (tcp://HOST:PORT): run there instead')
    parser.add_argument('--json', type=Path, metavar='OUT', help='write the results as JSON')
    add_law_flags(parser)
    return parser


def with_law_flags(study: Any, overrides: dict[str, Any]) -> Any:
    """``study`` with the law flags given (learner parameter names, ``laws.param_name``)
    over its file's ``settings:``.
    """
    from ilc_controller.laws import LAW_SETTINGS, param_name
    settings = {law: dict(values) for law, values in study.settings.items()}
    for law, cls in LAW_SETTINGS.items():
        for f in dataclasses.fields(cls):
            if param_name(law, f.name) in overrides:
                settings.setdefault(law, {})[f.name] = overrides[param_name(law, f.name)]
    return dataclasses.replace(study, settings=settings)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the study's table; exit 0 (converges everywhere), 2 (diverges) or 1."""
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    try:
        study = load_study(args.study)
        if args.samples is not None or args.seed is not None:
            if (args.samples is not None and args.samples < 1) or \
                    (args.seed is not None and args.seed < 0):
                raise StudyError('--samples must be >= 1 and --seed >= 0')
            study = dataclasses.replace(
                study, samples=study.samples if args.samples is None else args.samples,
                seed=study.seed if args.seed is None else args.seed)
        study = with_law_flags(study, law_overrides(args))
        result = run_study(study, args.dt, args.laws, args.n_lift, args.workers, args.scheduler)
        if args.json is not None:
            args.json.write_text(json.dumps(result.to_dict(), indent=1) + '\n')
    except (StudyError, OSError) as exc:
        print(f'robustness_study: error: {exc}', file=sys.stderr)
        return EXIT_ERROR
    print(result.table())
    where = f'dask at {args.scheduler}' if args.scheduler else \
        f'workers: {args.workers or "all CPUs"}'
    print(f'ran in {time.perf_counter() - t0:.1f} s ({where})', file=sys.stderr)
    if result.converges_everywhere:
        print('every law converges on every model')
        return EXIT_OK
    print('some law diverges on some model, or a model could not be built or analysed')
    return EXIT_DIVERGES


if __name__ == '__main__':
    sys.exit(main())
