#!/usr/bin/env python3
"""Run an iterative-learning-control experiment on the simulated slider.

Starts trajectory_server, slider_sim, pd_controller and ilc_learner as separate
processes in a private ROS domain (localhost discovery only), runs trial 0 (PD
only) and ILC iterations in lockstep, records one rosbag2/MCAP bag per trial and
writes runs/<YYYYmmdd-HHMMSS>_<name>/ with bags/, params.yaml, summary.csv,
summary.json, logs/ and learner/, and ends with the report built from the bags
(report/report.md and its figures, scripts/build_report.py; its path is printed last,
just after the time each phase took: make's set-up, start, trials, report, also in
summary.json phase_timings_s).
The report judges the figures against the paper's only for the paper's experiment.

Input: the experiment file (YAML, --config: ``shared:`` and per-node parameters under
``nodes:``, iterations, tolerance_m, timeouts), then the flags below. Output: the run
folder above (SI units: positions [m], currents [A], times [s]); on stdout the trials'
progress, ``done: K trials, max|e| ... m -> ... m`` and last the report's path.

Before any trial (while the node processes start), the ILC design is checked by the
convergence analysis (scripts/analyze_convergence.py; report in convergence.txt and
convergence.png): a design it flags is refused unless --allow-unsafe-design is given.

A node process that dies is restarted with the same parameters (at most
max_restarts times per node, experiment file; the learner resumes from its trial
store) and the trial it broke runs again; its bag is kept as
bags/trial_<k>_aborted. Faults are listed under "events" in summary.json.

With --composed (experiment file: composed: true) slider_sim and pd_controller run
as two nodes in one process (ilc_composition's lockstep_host, one executor), on the
same topics: the lockstep round trip skips the inter-process hop.

Before any node starts, the law settings are checked against the sample time, the
trial length and the loop (ilc_controller.settings_check: a Q cut-off at or above
Nyquist, a model-free step beyond its stability bound 2/‖P‖², learning from u_fb
without a feedback controller, a lead >= N, ...): each refusal is one line
"error: <setting> = <value> must be <bound> (try <value>)", exit code 2
(--allow-unsafe-design: a warning).

Every ilc_learner parameter has a flag of the same name with '-' for '_' (e.g.
--law model_free, --norm-optimal-error-weight 1e10): the same as
--set ilc_learner.<name>=VALUE (per-joint values: --set only). A --set value is read as
YAML, and any number (1e-6, 2E3, .5) as a number; NaN and inf are refused.

A stopped run (interrupted, failed, a full disk) continues with --resume RUN_DIR: the
experiment RUN_DIR/params.yaml ran, with this command line's changes (e.g. --iterations
40), written into RUN_DIR (bags, summary, learner/); the learner goes on from its last
stored trial in RUN_DIR/learner, the summary keeps the earlier trials. Giving that run's
--run-dir again does the same with the experiment of --config. An experiment that ends
before the stored trials is refused (exit code 2); the learner's storage_dir is always
the run folder's learner/.

Exit codes: 0 done, 1 failed (a node died too often or stalled), 2 bad
configuration, a refused law setting or a refused design, 3 done but a bag lost
samples, 4 done but a trial applied a feed-forward that was not the learner's, 5 the disk
of the run folder is full, or too small for the run before it starts (ilc_motion.disk_space:
one line naming the folder and its free space; the finished trials' bags are complete, the
unfinished trial's bag is removed), 130 interrupted (SIGINT or SIGTERM: every node is
stopped and every bag written so far is closed).

Examples:
  scripts/ros_env.sh python scripts/run_experiment.py                # the paper's experiment
  make run ARGS="--iterations 10 --tolerance 1e-5"
  make run ARGS="--pd-only --name baseline"
  make run ARGS=--composed
  make run ARGS="--set slider_sim.noise_std_m=1e-6 --set ilc_learner.q_cutoff_hz=100.0"
  make run ARGS="--set shared.dt_s=0.0005"                          # one value for all nodes
"""
from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path
from typing import Any

from ilc_motion.blas_threads import one_blas_thread

one_blas_thread()   # before numpy is imported; the node processes inherit it

import yaml  # noqa: E402
from ilc_motion.experiment import PAPER_EXPERIMENT  # noqa: E402
from ilc_motion.law_flags import add_law_flags, law_overrides, parse_value  # noqa: E402
from ilc_motion.errors import DiskFull  # noqa: E402
from ilc_motion.orchestrator import (DesignRefused, ExperimentConfig,  # noqa: E402
                                     ExperimentError, Orchestrator, SettingsRefused,
                                     check_shared_parameters, config_with_overrides,
                                     merge_node_overrides)
from ilc_motion.phase_timings import (add_to_summary, make_setup_seconds,  # noqa: E402
                                      phase_line)

DEFAULT_CONFIG = PAPER_EXPERIMENT  # the paper's experiment
EXIT_DISK_FULL = 5


def _parse_set(items: list[str]) -> dict[str, dict[str, Any]]:
    """``node.param=value`` (value: ``law_flags.parse_value``: YAML, 1e-6 a number,
    NaN / inf refused).
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition('=')
        node, dot, param = key.partition('.')
        if not sep or not dot or not node or not param:
            raise argparse.ArgumentTypeError(f'--set needs node.param=value, got {item!r}')
        out.setdefault(node, {})[param] = parse_value(value, f'--set {key}')
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='run_experiment.py', description=__doc__.split('\n\n')[0],
        epilog='\n\n'.join(__doc__.split('\n\n')[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--config', type=Path, default=None, metavar='YAML',
                        help='experiment file: per-node parameter overrides under "nodes:", '
                             'and iterations / tolerance_m / timeouts (default: '
                             f"{DEFAULT_CONFIG}; with --resume: the run's own)")
    parser.add_argument('--resume', type=Path, default=None, metavar='RUN_DIR',
                        help='continue the stopped run in RUN_DIR, writing into it (its '
                             'experiment, with the changes given here)')
    parser.add_argument('--iterations', type=int, default=None, metavar='K',
                        help='trials after trial 0 (default: from the config: 31, '
                             'i.e. 1 LFFC + 30 ILC; 0 with --pd-only)')
    parser.add_argument('--tolerance', type=float, default=None, metavar='M',
                        help='stop when max|e| <= M metres (default: config, 0 = run all)')
    parser.add_argument('--pd-only', action='store_true',
                        help='disable learning (Δu = 0): PD feedback only')
    parser.add_argument('--name', default=None, help='run name (folder suffix; default: config)')
    parser.add_argument('--run-dir', type=Path, default=None, metavar='DIR',
                        help='run folder (default: runs/<YYYYmmdd-HHMMSS>_<name>)')
    parser.add_argument('--domain-id', type=int, default=None, metavar='ID',
                        help='ROS_DOMAIN_ID to use, 1..101 (default: any free one)')
    parser.add_argument('--no-record', action='store_true', help='do not write bags')
    parser.add_argument('--composed', action='store_true',
                        help='run slider_sim and pd_controller as two nodes in one process '
                             '(ilc_composition lockstep_host; default: config, one process '
                             'per node)')
    parser.add_argument('--dds-partition', default=None, metavar='NAME',
                        help="keep the graph's data in DDS partition NAME (Fast DDS; a "
                             'node outside it never receives it nor reaches the graph; '
                             'default: config, none)')
    parser.add_argument('--strict-bags', action='store_true',
                        help='abort at the first bag that lacks samples (default: warn, '
                             'finish the experiment, exit code 3)')
    parser.add_argument('--lffc-trials', type=int, default=None, metavar='L',
                        help='trials 1..L run LFFC + PD, ILC after (default: config; the '
                             'paper experiment: 1)')
    parser.add_argument('--trial-timeout', type=float, default=None, metavar='S',
                        help='deadline for one trial in seconds (default: config, 60)')
    parser.add_argument('--allow-unsafe-design', action='store_true',
                        help='run an ILC design that the convergence analysis flags (default: '
                             'refuse it with exit code 2)')
    parser.add_argument('--no-report', action='store_true',
                        help='do not build report.md and its figures at the end (default: '
                             'build them from the bags; --no-record implies it)')
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                        help='override one node parameter (repeatable), e.g. '
                             'slider_sim.noise_std_m=1e-6 (applied after the '
                             'ilc_learner flags below)')
    add_law_flags(parser)
    return parser


def experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    """The experiment of the parsed command line: the file, the CLI's overrides, the
    ilc_learner flags, then --set; checked against the nodes' specs (ExperimentError,
    OSError, yaml.YAMLError, TypeError, argparse.ArgumentTypeError).
    """
    if args.resume is not None and args.config is None:
        config = ExperimentConfig.from_run(args.resume)
    else:
        config = ExperimentConfig.from_yaml(args.config or DEFAULT_CONFIG)
    iterations = args.iterations
    if iterations is None and args.pd_only:
        iterations = 0
    config = config_with_overrides(
        config, iterations=iterations, tolerance_m=args.tolerance, name=args.name,
        trial_timeout_s=args.trial_timeout, pd_only=True if args.pd_only else None,
        lffc_trials=args.lffc_trials,
        record=False if args.no_record else None,
        composed=True if args.composed else None,
        dds_partition=args.dds_partition,
        strict_bags=True if args.strict_bags else None,
        design_check='warn' if args.allow_unsafe_design else None)
    flags = law_overrides(args)
    if flags:
        config = merge_node_overrides(config, {'ilc_learner': flags}, where='flags')
    config = merge_node_overrides(config, _parse_set(args.set))
    config.validate()
    check_shared_parameters(config)
    return config


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from rich.console import Console
    from rich.markup import escape
    console = Console(highlight=False)
    try:
        config = experiment_config(args)
    except (OSError, yaml.YAMLError, ExperimentError, TypeError,
            argparse.ArgumentTypeError) as exc:
        console.print(f'[red]configuration error:[/] {escape(str(exc))}', soft_wrap=True)
        return 2

    if args.resume is not None and args.run_dir not in (None, args.resume):
        console.print(f'[red]configuration error:[/] --resume {args.resume} and --run-dir '
                      f'{args.run_dir} name two folders (--resume writes into its own)')
        return 2
    orchestrator = Orchestrator(config, run_dir=args.resume or args.run_dir,
                                domain_id=args.domain_id,
                                console=console)

    _on_signals(orchestrator)
    results = _run(console, orchestrator)
    if isinstance(results, int):
        return results
    if not results:   # cannot happen: a run with no trial left is refused before it starts
        console.print(f'[red]no trial ran[/]; {orchestrator.run_dir}')
        return 1
    first, last = results[0], results[-1]
    code = _outcome(console, orchestrator)
    if code == 0:
        console.print(f'[bold green]done[/]: {len(results)} trials, max|e| '
                      f'{first.max_abs_error_m:.3e} m (trial {first.k}) -> '
                      f'{last.max_abs_error_m:.3e} m (trial {last.k}); {orchestrator.run_dir}')
    return _report_and_timings(console, orchestrator, config.record and not args.no_report,
                               code)


def _on_signals(orchestrator: Orchestrator) -> None:
    """SIGINT and SIGTERM interrupt the run once (the orchestrator's clean shutdown)."""
    def on_signal(signum: int, _frame: object) -> None:
        # One interrupt is enough: further signals must not break the clean shutdown
        # (which is bounded: every node gets SIGINT, SIGTERM, SIGKILL, 5 s each).
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        orchestrator.interrupt(signum)  # raises KeyboardInterrupt, or defers it
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)


def _run(console: Any, orchestrator: Orchestrator) -> list[Any] | int:
    """The trials' results, or the exit code of a run that stopped (printed why)."""
    try:
        results = orchestrator.run()
        if orchestrator.pending_interrupt is not None:  # signalled during the shutdown
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        console.print(f'[yellow]interrupted: nodes stopped, bags closed; partial results in '
                      f'{orchestrator.run_dir}[/]')
        return 130
    except SettingsRefused as exc:   # before any node started
        for line in exc.lines:
            console.print(f'error: {line}', markup=False, soft_wrap=True)
        return 2
    except DesignRefused as exc:
        console.print(f'[red]refused:[/] {exc}')
        return 2
    except DiskFull as exc:
        console.print(f'error: {exc}', markup=False, soft_wrap=True)
        return EXIT_DISK_FULL
    except ExperimentError as exc:
        console.print(f'[red]experiment failed:[/] {exc}')
        console.print(f'logs: {orchestrator.run_dir / "logs"}')
        return 1
    return results


def _report_and_timings(console: Any, orchestrator: Orchestrator, build: bool,
                        code: int) -> int:
    """Build the report (``build``), add the phases' times to summary.json and print
    them; the exit code (``code``, or that of a full disk or an interrupt).
    """
    extra: dict[str, Any] = {'setup': make_setup_seconds()}
    report = None
    if build:
        t_report = time.monotonic()
        try:
            report = _report(console, orchestrator.run_dir)
        except DiskFull as exc:
            console.print(f'error: {exc}', markup=False, soft_wrap=True)
            return EXIT_DISK_FULL
        except KeyboardInterrupt:
            console.print('[yellow]interrupted while building the report; the run is '
                          f'complete in {orchestrator.run_dir}[/]')
            return 130
        extra['report'] = time.monotonic() - t_report
    timings = add_to_summary(orchestrator.run_dir, extra)
    console.print(phase_line({**orchestrator.phase_s, **timings}))
    if report is not None:
        console.print(f'report: [bold]{report}[/]')
    return code


def _outcome(console: Any, orchestrator: Orchestrator) -> int:
    """Print what went wrong in a finished run; its exit code (0, 3 or 4)."""
    if orchestrator.restarts:
        console.print(f'[yellow]recovered from {sum(orchestrator.restarts.values())} node '
                      f'exit(s) {orchestrator.restarts}; aborted bags: '
                      f'{orchestrator.aborted_bags or "none"}[/]')
    if orchestrator.foreign_feedforward_trials:
        console.print(f'[red]trial(s) {orchestrator.foreign_feedforward_trials} applied a '
                      "feed-forward that was not the learner's[/] (summary.json events)")
        return 4
    if orchestrator.incomplete_bags:
        console.print(f'[red]{len(orchestrator.incomplete_bags)} bag(s) lost samples:[/]\n'
                      + '\n'.join(orchestrator.incomplete_bags))
        return 3
    return 0


def _report(console: Any, run_dir: Path) -> Path | None:
    """Build report.md and its figures from the run's bags; its path (None: failed)."""
    from ilc_motion.report import build_report
    from ilc_motion.report_data import ReportError
    from ilc_motion.report_workers import available_cpus
    console.print('building the report (report.md and figures, from the bags) ...')
    try:
        return build_report(run_dir, log=lambda msg: console.print(f'[yellow]{msg}[/]'),
                            workers=available_cpus())
    except (ReportError, OSError) as exc:
        from ilc_motion.disk_space import disk_full_line, is_disk_full
        if is_disk_full(exc):   # its figures may be 0 bytes or cut: none is kept
            import shutil
            shutil.rmtree(run_dir / 'report', ignore_errors=True)
            raise DiskFull(disk_full_line(run_dir, exc, "while writing the report (its "
                                          "partial folder removed); the trials' bags are "
                                          'complete')) from exc
        console.print(f'[red]no report:[/] {exc}')
        return None


if __name__ == '__main__':
    sys.exit(main())
