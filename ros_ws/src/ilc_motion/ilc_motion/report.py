"""Markdown + PNG report of a run folder, computed from its trial bags only.

``build_report(run_dir, out_dir)`` reads ``<run>/bags/trial_*`` (rosbag2 MCAP, via
:mod:`ilc_motion.bags`; no ROS needed), computes the tracking error of every trial
from the standard messages (state stamps matched to reference samples,
:func:`ilc_motion.bags.error_from_bag`) and writes ``report.md`` with the
counterparts of the paper's Figs 6-9:

- ``fig6_pd_only.png``: PD-only trial, r and y vs t, e vs t;
- ``fig7_lffc_pd.png`` (+ ``fig7b_lffc_parameters.png``): LFFC + PD trial, if any;
- ``fig8_ilc.png``: last ILC iteration's y over r, and ε = Σ|r − y| per iteration;
- ``fig9_last_iteration_error.png``: last iteration's e vs t, disturbance marked;
- ``learning_curve.png``: max|e| and RMS per iteration (log scale);

plus the paper-vs-measured table (pass/fail) and the per-trial table. The table
judges the run against the paper only when the run is the paper's experiment
(params.yaml ``paper_setup.is_paper``, written by the orchestrator: name, iterations
and every node parameter as in scripts/config/default_experiment.yaml); any other run
gets its measured figures and the differences, without PASS/FAIL or paper bounds.
``params.yaml`` and ``summary.json`` are optional: labels, phases of bags without
trial data, the
disturbance start and the ideal LFFC parameters come from them when present.

The parts: :mod:`ilc_motion.report_data` (what a run is), :mod:`ilc_motion.report_load`
(reading the bags), :mod:`ilc_motion.report_figures` (the PNGs),
:mod:`ilc_motion.report_workers` (the worker processes); here the text.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .report_data import PAPER, PARAM_UNITS, ReportError, RunData, TrialResult, fmt, sci
from .report_figures import (ideal_lffc, ilc_figure, last_error_figure, learning_curve,
                             lffc_parameter_figure, pyplot, tracking_figure)
from .report_load import load_run_with
from .report_workers import PARALLEL_MIN_BYTES, Workers, available_cpus, with_trial

__all__ = ['ComparisonRow', 'paper_comparison', 'build_report', 'main']

EPILOG = """\
Input: RUN_DIR, a run folder of run_experiment.py: its trial bags (bags/trial_NNNN,
rosbag2 MCAP; e = r - y [m] from the recorded reference and state), and if present its
params.yaml and summary.json; or one bag directory.

Output: OUT (default RUN_DIR/report)/report.md, the trials' figures (metres, amperes,
seconds) as PNG next to it (fig6_pd_only.png, fig7_lffc_pd.png, fig8_ilc.png,
fig9_last_iteration_error.png, learning_curve.png, ...); the last line on stdout is
"report: <path of report.md>"; warnings (an unreadable bag, skipped) on stderr.

Exit codes: 0 written; 1 no folder, no bag or no readable bag, or the report cannot be
written; 2 bad arguments (argparse, --workers < 1); 130 interrupted.

Example:
  scripts/ros_env.sh python scripts/build_report.py runs/<run> --workers 2
"""


@dataclass(frozen=True)
class ComparisonRow:
    """One line of the paper-vs-measured table."""

    figure: str
    paper: str
    measured: str
    trial: str
    result: str  # 'PASS', 'FAIL' or 'n/a'


def paper_comparison(run: RunData) -> list[ComparisonRow]:
    """Paper figures beside the measured ones (pass = measured below the paper's bound)."""
    rows = []

    def peak(figure: str, trial: TrialResult | None, bound: float, what: str) -> None:
        if trial is None:
            rows.append(ComparisonRow(figure, f'< {sci(bound)} m', f'no {what} trial', '—', 'n/a'))
        else:
            rows.append(ComparisonRow(figure, f'< {sci(bound)} m',
                                      f'{fmt(trial.max_abs_error_m)} m',
                                      f'k = {trial.k}',
                                      'PASS' if trial.max_abs_error_m < bound else 'FAIL'))

    pd, lffc, ilc = run.of_phase('pd'), run.of_phase('lffc'), run.of_phase('ilc')
    peak('PD-only peak max|e| (Fig. 6)', pd[0] if pd else None, PAPER['pd_peak_m'], 'PD-only')
    peak('LFFC + PD peak max|e| (Fig. 7)', lffc[0] if lffc else None, PAPER['lffc_peak_m'],
         'LFFC')
    peak('ILC last-iteration peak max|e| (Fig. 9)', ilc[-1] if ilc else None,
         PAPER['ilc_peak_m'], 'ILC')
    bound = PAPER['ilc_peak_m']
    first = next((i for i, t in enumerate(ilc) if t.max_abs_error_m < bound), None)
    if not ilc:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', 'no ILC trial', '—', 'n/a'))
    elif first is None:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', f'not reached in {len(ilc)} iterations',
                                  f'k = {ilc[0].k}..{ilc[-1].k}', 'FAIL'))
    else:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', f'{first + 1} ILC iterations',
                                  f'k = {ilc[first].k}', 'PASS'))
    return rows


def _start_note(run: RunData, trial: TrialResult) -> str:
    """A sentence on the unlearnable start error of ``trial`` when the reference does
    not start at the plant's initial state (summary.json ``reference_start``) or the
    largest error is at the start; '' otherwise.
    """
    from ilc_controller.metrics import start_split
    if trial.t.size < 2:
        return ''
    s = start_split(np.zeros_like(trial.e), -trial.e, float(trial.t[1] - trial.t[0]))
    start: Any = run.summary.get('reference_start') if isinstance(run.summary, dict) else None
    away = isinstance(start, dict) and start.get('at_rest') is False
    if not (away or s.max_abs_error_start_m > s.max_abs_error_rest_m):
        return ''
    why = ("the reference does not start at the plant's initial state ("
           + '; '.join(start.get('problems', [])) + ')' if away
           else 'the largest error is at the start of the trial')
    return (f' Start of the trial: {why}; max|e| over the first {s.window_s:g} s = '
            f'{fmt(s.max_abs_error_start_m)} m, which learning cannot remove (the plant '
            f'starts every trial at rest), and {fmt(s.max_abs_error_rest_m)} m over the rest.')


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    out += ['| ' + ' | '.join(str(c).replace('|', '\\|') for c in row) + ' |' for row in rows]
    return out


def _count(got: int, expected: int) -> str:
    return str(got) if got == expected else f'{got} ⚠'


def build_report(run_dir: Path | str, out_dir: Path | str | None = None,
                 log: Any = None, workers: int = 1) -> Path:
    """Write ``report.md`` and the PNG figures; returns the report path (``workers``:
    processes that read the bags and draw the one-trial figures, as :func:`load_run`
    says; the same report).

    Raises:
        ReportError: no folder, no bags, or none readable.
    """
    with Workers(workers) as pool:
        return _build_report(run_dir, out_dir, log, pool)


def _build_report(run_dir: Path | str, out_dir: Path | str | None, log: Any,
                  pool: Workers) -> Path:
    run = load_run_with(run_dir, log, pool)
    out = Path(out_dir) if out_dir is not None else run.run_dir / 'report'
    out.mkdir(parents=True, exist_ok=True)
    figures: list[str] = []
    md = _header(run) + _comparison_section(run)
    md += _pd_section(run, pool, out, figures)
    md += _lffc_section(run, pool, out, figures)
    md += _ilc_section(run, pool, out, figures)
    learning_curve(pyplot(), run, out / 'learning_curve.png')
    pool.wait()
    figures.append('learning_curve.png')
    md += ['## Learning curve', '', '![learning curve](learning_curve.png)', '']
    md += _trials_section(run)
    md += _timing_section(run)
    notes = [f'- k = {t.k}: {n}' for t in run.trials for n in t.notes] + \
            [f'- {w}' for w in run.warnings]
    if notes:
        md += ['## Notes', ''] + notes + ['']
    md += ['Figures: ' + ', '.join(f'`{f}`' for f in figures) + '.', '']
    report = out / 'report.md'
    report.write_text('\n'.join(md))
    return report


def _paper(run: RunData, text: str) -> str:
    return f' (paper: {text})' if run.is_paper else ''


def _header(run: RunData) -> list[str]:
    """Title, run folder, unreadable bags, trial counts and the disturbance start."""
    md: list[str] = [f'# ilc-motion report: {run.name}', '',
                     f'Run folder: `{run.run_dir}`. Computed from the trial bags only '
                     f'(e = r − y, state stamps matched to reference samples); '
                     f'{len(run.trials)} readable trial bag(s)'
                     + (f', **{len(run.bad)} unreadable**' if run.bad else '') + '.', '']
    if run.bad:
        md += ['## Unreadable bags', '',
               'These bags were skipped; the report is built from the others.', '']
        md += [f'- `{b.path.name}`: {b.reason}' for b in run.bad] + ['']
    pd, lffc, ilc = run.of_phase('pd'), run.of_phase('lffc'), run.of_phase('ilc')
    first_n = run.trials[0].t.size
    dt = float(run.trials[0].t[1] - run.trials[0].t[0]) if first_n > 1 else float('nan')
    md += [f'N = {first_n} samples, dt = {dt * 1e3:.3g} ms; trials: '
           f'{len(pd)} PD-only, {len(lffc)} LFFC + PD, {len(ilc)} ILC'
           + (f', {len(exc)} excitation (model-free law: not counted as ILC iterations)'
              if (exc := run.of_phase('excitation')) else '') + '. '
           f'Disturbance start t = {run.disturbance_start_s:g} s ({run.disturbance_source})'
           + ('' if first_n and run.trials[0].t[0] <= run.disturbance_start_s
              <= run.trials[0].t[-1] else ', outside the trial: not marked') + '.', '']
    return md


def _comparison_section(run: RunData) -> list[str]:
    """Paper vs measured (PASS/FAIL) for the paper's experiment, else the measured figures."""
    if run.is_paper:
        md = ['## Paper vs measured', '']
        return md + _table(['figure', 'paper', 'measured', 'trial', 'result'],
                           [(r.figure, r.paper, r.measured, r.trial, f'**{r.result}**')
                            for r in paper_comparison(run)]) + ['']
    diffs = run.paper_differences
    md = ['## Measured figures', '',
          "This run is not the paper's experiment ("
          + ('differences: ' + '; '.join(f'`{d}`' for d in diffs[:12])
             + (f'; and {len(diffs) - 12} more' if len(diffs) > 12 else '')
             if diffs else 'no params.yaml record that it is')
          + "), so its figures are shown without judging them against the paper's.", '']
    return md + _table(['figure', 'measured', 'trial'],
                       [(r.figure.replace('peak max', 'max'), r.measured, r.trial)
                        for r in paper_comparison(run)
                        if not r.figure.startswith('ILC iterations to')]) + ['']


def _pd_section(run: RunData, pool: Workers, out: Path, figures: list[str]) -> list[str]:
    """Fig. 6 counterpart: the first PD-only trial."""
    md = ['## Fig. 6 counterpart: PD only', '']
    pd = run.of_phase('pd')
    if not pd:
        return md + ['No PD-only trial (all-zero feed-forward) among the readable bags.', '']
    pool.draw(tracking_figure, with_trial(run, pd[0]), pd[0], 'PD only (paper Fig. 6)',
              PAPER['pd_peak_m'] if run.is_paper else None, out / 'fig6_pd_only.png')
    figures.append('fig6_pd_only.png')
    return md + [f'Trial k = {pd[0].k}: max|e| = {fmt(pd[0].max_abs_error_m)} m'
                 f'{_paper(run, "< 7e-3 m")}.', '', '![PD only](fig6_pd_only.png)', '']


def _lffc_section(run: RunData, pool: Workers, out: Path, figures: list[str]) -> list[str]:
    """Fig. 7 counterpart: the first LFFC trial and its learned parameters."""
    md = ['## Fig. 7 counterpart: LFFC + PD', '']
    lffc = run.of_phase('lffc')
    if not lffc:
        return md + ['No LFFC trial in this run (no bag with `lffc/parameters`).', '']
    t = lffc[0]
    pool.draw(tracking_figure, with_trial(run, t), t, 'LFFC + PD (paper Fig. 7)',
              PAPER['lffc_peak_m'] if run.is_paper else None, out / 'fig7_lffc_pd.png')
    figures.append('fig7_lffc_pd.png')
    md += [f'Trial k = {t.k}: max|e| = {fmt(t.max_abs_error_m)} m{_paper(run, "< 3e-3 m")}.',
           '', '![LFFC + PD](fig7_lffc_pd.png)', '']
    if t.lffc is None:
        return md + ['The bag holds no `lffc/parameters` messages.', '']
    pool.draw(lffc_parameter_figure, with_trial(run, t), t, out / 'fig7b_lffc_parameters.png')
    figures.append('fig7b_lffc_parameters.png')
    last_vals = ', '.join(f'{n} = {v:.4g} {PARAM_UNITS.get(n, "")}'
                          for n, v in zip(t.lffc.names, t.lffc.values[-1]))
    ideal = ideal_lffc(run, t.joint_names[0] if t.joint_names else '')
    ideal_txt = ', '.join(f'{n} = {v:.4g}' for n, v in ideal.items()
                          if not isinstance(v, tuple))
    of_joint = (f' of the first joint, {t.joint_names[0]}'
                if len(t.joint_names) > 1 else '')
    return md + [f'Learned parameters{of_joint} ({t.lffc.values.shape[0]} messages), last: '
                 f'{last_vals}.'
                 + (f' Ideal (params.yaml): {ideal_txt}.' if ideal_txt else ''), '',
                 '![LFFC parameters](fig7b_lffc_parameters.png)', '']


def _ilc_section(run: RunData, pool: Workers, out: Path, figures: list[str]) -> list[str]:
    """Figs 8 / 9 counterparts: the last ILC iteration, before and after the disturbance."""
    md = ['## Fig. 8 / 9 counterparts: ILC', '']
    ilc = run.of_phase('ilc')
    if not ilc:
        return md + ['No ILC trial among the readable bags.', '']
    last = ilc[-1]
    pool.draw(last_error_figure, with_trial(run, last), last,
              out / 'fig9_last_iteration_error.png')
    ilc_figure(pyplot(), run, last, out / 'fig8_ilc.png')  # every trial's ε: here
    figures += ['fig8_ilc.png', 'fig9_last_iteration_error.png']
    after = last.t >= run.disturbance_start_s
    before = ~after
    split = ''
    if np.any(after) and np.any(before):
        peak_before = float(np.max(np.abs(last.e[:, before])))
        split = (f' Before the disturbance max|e| = {fmt(peak_before)}'
                 f' m, from t = {run.disturbance_start_s:g} s on '
                 f'{fmt(float(np.max(np.abs(last.e[:, after]))))} m.')
    if len(last.joint_max_abs_error_m) > 1:
        split += ' Per joint: ' + ', '.join(
            f'{name} {fmt(v)} m' for name, v in zip(last.joint_names,
                                                   last.joint_max_abs_error_m)) + '.'
    return md + [f'Last ILC iteration k = {last.k}: max|e| = {fmt(last.max_abs_error_m)} m, '
                 f'ε = {last.sum_abs_error_m:.4g} m{_paper(run, "< 2e-4 m")}.' + split
                 + _start_note(run, last), '',
                 '![ILC](fig8_ilc.png)', '',
                 '![last iteration error](fig9_last_iteration_error.png)', '']


def _trials_section(run: RunData) -> list[str]:
    """The per-trial table (a max|e| column per joint when there are several)."""
    md = ['## Trials', '']
    names = run.trials[0].joint_names if run.trials else ()
    several = len(names) > 1 and all(t.joint_names == names for t in run.trials)
    joint_cols = [f'max\\|e\\| {name} [m]' for name in names] if several else []
    md += _table(['k', 'phase', 'max\\|e\\| [m]', *joint_cols, 'RMS e [m]', 'ε = Σ\\|e\\| [m]',
                  'states', 'commands', 'bag', 'e from'],
                 [(str(t.k), t.phase, f'{t.max_abs_error_m:.6e}',
                   *([f'{v:.6e}' for v in t.joint_max_abs_error_m] if several else []),
                   f'{t.rms_error_m:.6e}',
                   f'{t.sum_abs_error_m:.6e}', _count(t.states, t.t.size + 1),
                   _count(t.commands, t.t.size), f'`{t.bag.name}`', t.source)
                  for t in run.trials]) + ['']
    if several:
        md += ["max|e| is the largest over the joints; RMS and ε are over every joint's "
               'samples.', '']
    md += ['States / commands: messages in the bag (expected N + 1 / N; ⚠ = fewer or '
           'more). "e from": the bag\'s states matched to the reference, or the trial data '
           'when the bag lost states.', '']
    return md


def _timing_section(run: RunData) -> list[str]:
    """The wall-clock plant's command timing per trial (nothing for a lockstep run)."""
    timed = [t for t in run.trials if t.timing is not None]
    if not timed:
        return []
    md = ['## Command timing (wall-clock plant)', '',
          "Per trial, from the bag's `slider/command_timing`: commands on time / late / "
          'missing of N and the state-to-command latency. The learner refuses a trial '
          'above its `max_command_miss_fraction`; the orchestrator runs it again (its bag '
          'is set aside as `trial_<k>_aborted`).', '']
    md += _table(['k', 'on time', 'late', 'missing', 'miss [%]', 'p50 [ms]', 'p99 [ms]',
                  'max [ms]'],
                 [(str(t.k), str(t.timing.commands_on_time), str(t.timing.commands_late),
                   str(t.timing.commands_missing), f'{100 * t.timing.miss_fraction:.2f}',
                   f'{t.timing.latency_p50_s * 1e3:.3f}', f'{t.timing.latency_p99_s * 1e3:.3f}',
                   f'{t.timing.latency_max_s * 1e3:.3f}') for t in timed]) + ['']
    return md


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``build_report.py RUN_DIR [--out DIR] [--workers N]``; exit 1 with a clear
    message on errors.
    """
    import argparse
    parser = argparse.ArgumentParser(description='Markdown + PNG report of an ilc-motion run '
                                     'folder, computed from its trial bags.', epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('run_dir', type=Path, help='run folder (runs/<stamp>_<name>/)')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default RUN_DIR/report)')
    parser.add_argument('--workers', type=int, default=available_cpus(),
                        help='processes that read the bags and draw the one-trial figures '
                        '(default: the CPUs this process may use, %(default)s here; 1 = this '
                        f'process only; bags under {PARALLEL_MIN_BYTES >> 20} MB in all: '
                        'this process)')
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')

    def log(msg: str) -> None:
        print(f'warning: {msg}', file=sys.stderr)

    try:
        report = build_report(args.run_dir, args.out, log=log, workers=args.workers)
    except ReportError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'error: cannot write the report: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted: the report is not complete', file=sys.stderr)
        return 130
    print(f'report: {report}')
    return 0
