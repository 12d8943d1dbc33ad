#!/usr/bin/env python3
"""Issue 10's comparison table over ROS: for each case and law, one run of
scripts/run_experiment.py from the LFFC start (trial 0 PD, trial 1 LFFC, 10 ILC
iterations; model_free: 21 trials, its EXCITATION trials in between), one Markdown
row each from the run's summary.json and convergence.txt. Not a test: a measurement
(each run ~1.5-3 min on the loaded 2-core machine; say the load).

    scripts/ros_env.sh nice -n 10 python benchmarks/law_table.py --cases b c --laws gradient
    scripts/ros_env.sh python benchmarks/law_table.py --rows runs/law_table/b_gradient ...

Cases (benchmarks/README.md, "Learning laws"): (a) the default experiment; (b) the flexible plant,
(c) the rigid plant of 0.39 kg, both with the Table-1 rigid design model (0.3 kg, the
default PD; an explicit ``model_file`` for the model-based laws); (d) (a) plus 1e-6 m
position noise. Columns: the benchmarks/README.md table's, then "bags complete" (every trial's
``bag_complete`` and N + 1 distinct states) and the design check's verdict line.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from ilc_motion.run_folder import DEFAULT_RUNS_DIR

REPO = Path(__file__).resolve().parents[1]
ILC_ITERATIONS = 10
#: Each case: its label, its ``--set`` options (values parsed as YAML: 1.0e-6, not 1e-6,
#: which YAML reads as a string), whether it needs the Table-1 design model file.
CASES: dict[str, tuple[str, list[str], bool]] = {
    'a': ('(a) ROS', [], False),
    'b': ('(b) ROS, flexible', ['slider_sim.model=flexible'], True),
    'c': ('(c) ROS, mass +30 %', ['slider_sim.mass_kg=0.39'], True),
    'd': ('(d) ROS, noise', ['slider_sim.noise_std_m=1.0e-6'], False),
}
LAWS = ('pd_type', 'norm_optimal', 'gradient', 'inverse', 'model_free')
HEADER = ('| case | law | iters to 1e-5 m | iters to 1e-6 m | max\\|e\\| after 10 | '
          'RMS after 10 | max\\|e\\| after 30 | floor (best) | update [ms] | bags complete | '
          'design check |\n' + '|---' * 11 + '|')
#: Line prefixes of convergence.txt's verdict (ilc_motion.design_analysis / design_check).
VERDICT_PREFIXES = ('design OK', 'FLAGGED design', 'convergence analysis:',
                    'analyze_convergence: error')


def table1_design_model(path: Path) -> Path:
    """The Table-1 rigid slider with the default PD as a ``rigid_slider`` model file."""
    from ilc_model.model_file import write_rigid_slider_model
    from ilc_motion.experiment import node_defaults
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_rigid_slider_model(path, node_defaults('slider_sim'),
                                    node_defaults('pd_controller'))


def run_args(case: str, law: str, run_dir: Path, design_file: Path) -> list[str]:
    """run_experiment.py's arguments for (case, law)."""
    from ilc_controller.laws import MODEL_LAWS, needs_excitation
    _, sets, explicit_design = CASES[case]
    sets = [*sets, f'ilc_learner.law={law}']
    if explicit_design and law in MODEL_LAWS:
        sets.append(f'ilc_learner.model_file={design_file}')
    # One ILC iteration per trial after the LFFC one; model_free: one EXCITATION more each.
    iterations = 1 + ILC_ITERATIONS * (2 if needs_excitation(law) else 1)
    return ['--iterations', str(iterations), '--no-report', '--run-dir', str(run_dir),
            '--name', run_dir.name, *[a for s in sets for a in ('--set', s)]]


def _m(x: float) -> str:
    """A length [m] as the benchmarks table writes it: 1.33e-5."""
    return f'{x:.2e}'.replace('e-0', 'e-').replace('e+0', 'e+')


def _first_at(errors: list[float], bound: float) -> str:
    return next((str(i) for i, e in enumerate(errors, 1) if e <= bound), '–')


def verdict_line(text: str) -> str:
    """The design check's verdict line of a convergence.txt ('–' if none)."""
    return next((ln.strip() for ln in text.splitlines()
                 if ln.strip().startswith(VERDICT_PREFIXES)), '–')


def table_row(run_dir: Path, case_label: str, law: str) -> str:
    """The Markdown row of a finished run (its summary.json and convergence.txt)."""
    summary: dict[str, Any] = json.loads((run_dir / 'summary.json').read_text())
    trials = summary['trials']
    ilc = [t for t in trials if t.get('phase') == 'ilc']
    errors = [t['max_abs_error_m'] for t in ilc]
    n = summary.get('n_samples')
    complete = bool(trials) and all(t.get('bag_complete') is True and n is not None
                                    and t.get('states_distinct') == n + 1 for t in trials)
    conv = run_dir / 'convergence.txt'
    verdict = verdict_line(conv.read_text()) if conv.exists() else '–'
    if len(ilc) >= ILC_ITERATIONS:
        after = ilc[ILC_ITERATIONS - 1]
        max10, rms10 = _m(after['max_abs_error_m']), _m(after['rms_error_m'])
    else:
        max10 = rms10 = f'– ({len(ilc)} ILC trials run)'
    if errors:
        best = min(range(len(errors)), key=errors.__getitem__)
        floor = f'{_m(errors[best])} (at {best + 1})'
    else:
        floor = '–'
    extra = ' (+1 excitation trial each)' if any(t.get('phase') == 'excitation'
                                                 for t in trials) else ''
    cells = [case_label, law + extra, _first_at(errors, 1e-5), _first_at(errors, 1e-6),
             max10, rms10, f'– ({len(ilc)} ILC trials run)', floor, '–',
             f'{"yes" if complete else "NO"} ({len(trials)} bags)', verdict]
    return '| ' + ' | '.join(cells) + ' |'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description='The learning laws over ROS: prints one Markdown table row per case and '
                    'law.',
        epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--cases', nargs='+', choices=sorted(CASES), default=['a'])
    parser.add_argument('--laws', nargs='+', choices=LAWS, default=['pd_type'])
    parser.add_argument('--out', type=Path, default=DEFAULT_RUNS_DIR / 'law_table',
                        help='folder of the runs, one <case>_<law> each (default: %(default)s)')
    parser.add_argument('--rows', nargs='+', type=Path, metavar='RUN_DIR',
                        help='only print the rows of finished runs <case>_<law> (no run)')
    args = parser.parse_args(argv)
    print(HEADER)
    if args.rows:
        for run_dir in args.rows:
            case, _, law = run_dir.name.partition('_')
            print(table_row(run_dir, CASES[case][0], law), flush=True)
        return 0
    design_file = table1_design_model(args.out / 'design_table1.yaml')
    code = 0
    for case in args.cases:
        for law in args.laws:
            run_dir = args.out / f'{case}_{law}'
            cmd = [sys.executable, str(REPO / 'scripts' / 'run_experiment.py'),
                   *run_args(case, law, run_dir, design_file)]
            with open(args.out / f'{case}_{law}.log', 'w') as log:
                rc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode
            code = code or rc
            if (run_dir / 'summary.json').exists():
                print(table_row(run_dir, CASES[case][0], law) + ('' if rc == 0 else
                      f' exit code {rc}'), flush=True)
            else:
                print(f'| {CASES[case][0]} | {law} | run failed, exit code {rc} '
                      f'({args.out / f"{case}_{law}.log"}) |', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
