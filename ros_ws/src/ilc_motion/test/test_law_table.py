"""benchmarks/law_table.py's table building: a run folder's summary.json and
convergence.txt (written here, no ROS) into one Markdown row of issue 10's table.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

N = 10000


@pytest.fixture
def law_table(load_script):
    return load_script('law_table', Path(__file__).resolve().parents[4] / 'benchmarks')


def _trial(k: int, phase: str, max_e: float, rms: float, distinct: int = N + 1,
           complete: bool = True) -> dict:
    return {'k': k, 'phase': phase, 'max_abs_error_m': max_e, 'rms_error_m': rms,
            'bag_complete': complete, 'states_distinct': distinct}


def _write_run(run_dir: Path, trials: list[dict], convergence: str | None) -> Path:
    run_dir.mkdir()
    (run_dir / 'summary.json').write_text(json.dumps({'n_samples': N, 'trials': trials}))
    if convergence is not None:
        (run_dir / 'convergence.txt').write_text(convergence)
    return run_dir


def _cells(row: str) -> list[str]:
    assert row.startswith('| ') and row.endswith(' |')
    return [c.strip() for c in row[2:-2].split(' | ')]


def test_row_of_a_run(law_table, tmp_path):
    # ILC iterations 1..10: 2e-5, 9e-6 (first <= 1e-5 at 2), ..., 8e-7 at 5 (first
    # <= 1e-6), best 5e-7 at 8, then up again to 7e-7 at 10.
    ilc = [2e-5, 9e-6, 4e-6, 1.5e-6, 8e-7, 7e-7, 6e-7, 5e-7, 6e-7, 7e-7]
    trials = [_trial(0, 'pd', 7e-3, 1e-3), _trial(1, 'lffc', 2.5e-3, 3e-4)] + [
        _trial(i + 2, 'ilc', e, e / 10) for i, e in enumerate(ilc)]
    run = _write_run(tmp_path / 'b_gradient', trials,
                     'design plant: rigid\nverdict: monotonic\ndesign OK (monotonic)\n'
                     'plot written to x.png\n')
    cells = _cells(law_table.table_row(run, '(b) ROS, flexible', 'gradient'))
    assert len(cells) == law_table.HEADER.splitlines()[0].count(' | ') + 1
    assert cells[:6] == ['(b) ROS, flexible', 'gradient', '2', '5', '7.00e-7', '7.00e-8']
    assert cells[7] == '5.00e-7 (at 8)'
    assert cells[9] == 'yes (12 bags)'
    assert cells[10] == 'design OK (monotonic)'


def test_incomplete_bag_and_model_free_plan(law_table, tmp_path):
    # model_free: EXCITATION and ILC alternate; only the ILC trials count as iterations;
    # one bag lost a state; never below 1e-5 m.
    trials = [_trial(0, 'pd', 7e-3, 1e-3), _trial(1, 'lffc', 2.5e-3, 3e-4)]
    for i in range(10):
        trials.append(_trial(2 + 2 * i, 'excitation', 5e-3, 5e-4))
        trials.append(_trial(3 + 2 * i, 'ilc', 2e-3 - 1e-5 * i, 1.8e-4,
                             distinct=N if i == 4 else N + 1))
    run = _write_run(tmp_path / 'd_model_free', trials,
                     'convergence analysis: not run: the model-free law has no design model\n')
    cells = _cells(law_table.table_row(run, '(d) ROS, noise', 'model_free'))
    assert cells[1] == 'model_free (+1 excitation trial each)'
    assert cells[2:6] == ['–', '–', '1.91e-3', '1.80e-4']
    assert cells[7] == '1.91e-3 (at 10)'
    assert cells[9] == 'NO (22 bags)'
    assert cells[10].startswith('convergence analysis: not run')


def test_short_run_without_design_check(law_table, tmp_path):
    trials = [_trial(0, 'pd', 7e-3, 1e-3), _trial(1, 'lffc', 2.5e-3, 3e-4),
              _trial(2, 'ilc', 1e-3, 1e-4, complete=False)]
    run = _write_run(tmp_path / 'a_pd_type', trials, None)
    cells = _cells(law_table.table_row(run, '(a) ROS', 'pd_type'))
    assert cells[4] == '– (1 ILC trials run)'
    assert cells[7] == '1.00e-3 (at 1)'
    assert cells[9] == 'NO (3 bags)'
    assert cells[10] == '–'


def test_every_case_and_law_is_a_valid_run_experiment_configuration(law_table, load_script,
                                                                     tmp_path):
    # run_experiment.py parses each --set value as YAML (1e-6 would be a string there).
    from ilc_motion.experiment import parameter_problems
    run_experiment = load_script('run_experiment')
    design = law_table.table1_design_model(tmp_path / 'design.yaml')
    for case in law_table.CASES:
        for law in law_table.LAWS:
            argv = law_table.run_args(case, law, tmp_path / f'{case}_{law}', design)
            args = run_experiment.build_parser().parse_args(argv)
            assert parameter_problems(run_experiment._parse_set(args.set), {}) == [], (case, law)
