r"""Convergence analysis of the ILC design before any trial runs.

    scripts/ros_env.sh python scripts/analyze_convergence.py \\
        [--config scripts/config/default_experiment.yaml] [--lead 0] [--q-cutoff 100] \\
        [--model flexible] [--plot out.png]

Prints the paper's learning circle (continuous, eq. 23, and sampled with the ZOH,
the lead z^λ and the backward difference) with its worst frequency, the lifted
spectral radius ρ and largest singular value σ of Q(I − L P) on a short horizon, the
verdict and the predicted converged max|e| on the default experiment (linear model),
and optionally draws the learning-circle (Nyquist) plot as a PNG.

Settings: the nodes' declared defaults (their ParamSpecs, the paper's experiment:
rigid Table-1 plant, printer profile, PD-type ILC from the PD output), then the
overrides of ``--config`` (default: scripts/config/default_experiment.yaml if it
exists): an experiment file (``shared:`` and ``nodes:``), a run's params.yaml, or keys
``slider_sim:``, ``pd_controller:``, ``ilc_learner:``, ``trajectory_server:``, each a
mapping of parameters, optionally under ``ros__parameters:``; other keys are ignored),
then the command-line flags.

:func:`analyze` returns a :class:`~ilc_motion.design_result.DesignAnalysis` (text,
verdict, flagged, the report object; its plot is drawn separately); :func:`main` is the
command. The parts: :mod:`ilc_motion.design_parser` (the flags),
:mod:`ilc_motion.design_config` (the design from the configuration),
:mod:`ilc_motion.design_law` (a model-based law), :mod:`ilc_motion.design_plots`.

Exit code: 0 for a monotonic or asymptotically convergent design, 2 for a flagged
design (divergent, or sampled learning circle > 1: transient growth on long trials),
1 for bad arguments or configuration.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ilc_controller.convergence import analyze_convergence
from ilc_controller.learning_circles import measured_learning_circle
from ilc_model.frequency_response import FrequencyResponse

from .design_config import ConfigError, resolve_joints
from .design_coupled import coupled_analysis
from .design_law import analyze_other_law
from .design_parser import EXIT_ERROR, EXIT_FLAGGED, EXIT_OK, build_parser
from .design_plots import plot_learning_circle
from .design_result import DesignAnalysis, load_true_model, measured_line
from .study_view import study_analysis, uses_study

__all__ = ['analyze', 'write_json', 'main']


def analyze(args: argparse.Namespace) -> DesignAnalysis:
    """Analyse the design ``args`` describes (see :func:`build_parser`), joint by joint
    (each joint's loop alone) and, for a MIMO law over several joints, that law on the
    joints' coupled model (``design_coupled``: the force coupling included).

    Raises:
        ConfigError: bad configuration or argument.
    """
    designs = resolve_joints(args)
    results = [(joint, _analyze_one(d, args)) for joint, d in designs]
    if len(results) == 1:
        return results[0][1]
    lines: list[str] = []
    for joint, res in results:
        lines += [f'joint {joint}:'] + [f'  {sub}' for line in res.lines
                                        for sub in line.splitlines()]
    flagged = [(f'joint {joint}', res.verdict) for joint, res in results if res.flagged]
    parts = [f'{joint}: {res.verdict.removeprefix("design OK (").removesuffix(")")}'
             for joint, res in results]
    coupled = coupled_analysis(designs, args)
    if coupled is not None:
        lines += coupled[0]
        parts.append(f'coupled: {coupled[2]}')
        if coupled[1]:
            flagged.append(('coupled model', coupled[2]))
    if flagged:
        verdict = 'FLAGGED design: ' + '; '.join(f'{j}: {v}' for j, v in flagged)
    else:
        verdict = 'design OK (' + '; '.join(parts) + ')'

    def plot(path: Path) -> None:
        """One plot per joint: ``<stem>_<joint><suffix>`` next to ``path``."""
        for joint, res in results:
            res.plot(path.with_name(f'{path.stem}_{joint}{path.suffix}'))
    return DesignAnalysis(lines, bool(flagged), verdict, [res.report for _, res in results],
                          plot if any(res.can_plot for _, res in results) else None)


def _analyze_one(d: dict[str, Any], args: argparse.Namespace) -> DesignAnalysis:
    """The analysis of one joint's design ``d`` (:func:`resolve`)."""
    if uses_study(d):
        return study_analysis(d, args, DesignAnalysis, ConfigError)
    if d['law'] != 'pd_type':
        return analyze_other_law(d, args)
    s = d['settings']
    report = analyze_convergence(
        d['plant'],
        d['dt'],
        d['pd_kp'],
        d['pd_kd'],
        s,
        n_lift=args.n_lift,
        reference=d['reference'],
        disturbance=d['disturbance'],
        initial_position_m=d['initial_position_m'],
        predict=not args.no_predict,
        max_iterations=args.max_iterations,
    )
    lines = [
        f'design plant: {d["model"]} (linear part), dt = {d["dt"]:g} s, '
        f'PD Kp = {d["pd_kp"]:g} A/m, Kd = {d["pd_kd"]:g} A s/m; '
        f'ILC kp = {s.kp:g}, kd = {s.kd_s:g}, lead = {s.lead_samples}, '
        f'signal = {s.learning_signal}, Q = {s.q_cutoff_hz:g} Hz (order {s.q_order})',
        report.summary(),
    ]
    title = (
        f'{d["model"]} plant, PD {d["pd_kp"]:g}/{d["pd_kd"]:g}, ILC from {s.learning_signal}: '
        f'kp {s.kp:g}, kd {s.kd_s:g} s, lead {s.lead_samples}, '
        f'Q {"none" if s.q_cutoff_hz == 0 else f"{s.q_cutoff_hz:g} Hz"}'
    )
    measured = None
    if d['true_model_file'] is not None:
        true_model = load_true_model(d, None)
        if not isinstance(true_model, FrequencyResponse):
            lines.append(
                'note: pd_type uses --true-model-file only as a measured frequency response'
            )
        else:
            try:
                measured = measured_learning_circle(s, true_model, args.min_coherence)
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            lines.append(measured_line(true_model, measured[0], measured[2], args))
    grows = measured is not None and measured[0].size and float(np.max(measured[2])) > 1.0
    return DesignAnalysis(
        lines,
        bool(report.flagged or grows),
        _verdict(report, bool(grows)),
        report,
        lambda path: plot_learning_circle(report, path, title, measured),
    )


def _verdict(report: Any, grows: bool) -> str:
    """The PD-type design's verdict (``grows``: the measured learning circle > 1)."""
    if report.flagged or grows:
        why = 'divergent' if report.verdict == 'divergent' else 'transient growth'
        why = why if report.flagged else 'measured learning circle > 1'
        return (
            f'FLAGGED design ({why}): do not run it as is; add a lead of >= '
            f'{report.relative_degree} sample(s) and/or a Q-filter'
        )
    return f'design OK ({report.verdict})'


def write_json(result: DesignAnalysis, path: Path) -> None:
    """The verdict, the report lines and (a design study) its data as JSON at ``path``."""
    import json
    data: dict[str, Any] = {'verdict': result.verdict, 'flagged': result.flagged,
                            'lines': result.lines}
    if hasattr(result.report, 'to_dict'):
        data['study'] = result.report.to_dict()
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + '\n')


def main(argv: Sequence[str] | None = None) -> int:
    """The command: print the analysis, draw it with --plot; exit 0 (OK), 2 (flagged)
    or 1 (bad configuration).
    """
    args = build_parser().parse_args(argv)
    try:
        result = analyze(args)
    except ConfigError as exc:
        print(f'analyze_convergence: error: {exc}', file=sys.stderr)
        return EXIT_ERROR
    print('\n'.join(result.lines))
    if args.json is not None:
        write_json(result, args.json)
        print(f'JSON written to {args.json}')
    if args.plot is not None and result.can_plot:
        result.plot(args.plot)
        print(f'plot written to {args.plot}')
    if result.flagged:
        print(result.verdict, file=sys.stderr)
        return EXIT_FLAGGED
    print(result.verdict)
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
