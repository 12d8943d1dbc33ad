"""Report builder on small synthetic bags: numbers, figures, phases, broken bags."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('matplotlib')

from ilc_motion import report, report_load, report_workers  # noqa: E402
from ilc_motion.synthetic import write_trial_bag  # noqa: E402
from ilc_motion_common.array_codec import PHASE_LFFC  # noqa: E402

ROOT = Path(__file__).resolve().parents[4]
N, DT = 300, 0.01          # 3 s trials
T = np.arange(N) * DT
R = 0.05 * (1.0 - np.cos(2.0 * np.pi * T / 3.0))   # reference [m]
E_PD = 4.0e-3 * np.sin(2.0 * np.pi * T) + 1.0e-3 * (T > 2.0)   # known errors [m]
E_LFFC = 1.5e-3 * np.sin(2.0 * np.pi * T)
E_ILC1 = 6.0e-4 * np.sin(2.0 * np.pi * T + 0.3)
E_ILC2 = 1.0e-4 * np.sin(4.0 * np.pi * T)
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _figures(e: np.ndarray) -> tuple[float, float, float]:
    return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e))), float(np.sum(np.abs(e)))


def _bag(run: Path, k: int) -> Path:
    return run / 'bags' / f'trial_{k:04d}'


def _make_run(run: Path, lffc: bool = True, params: bool = True) -> dict[int, np.ndarray]:
    """PD trial 0, [LFFC trial 1], ILC trials; returns {k: e}."""
    errors = {0: E_PD}
    du = 0.1 * np.sin(2.0 * np.pi * T)
    write_trial_bag(_bag(run, 0), 0, R, R - E_PD, DT, start_ns=10**18)
    k = 1
    if lffc:
        pars = [(t, (0.05 * t / 3.0, 0.5 * t / 3.0, 0.08, -0.1 * (t > 2.0)))
                for t in np.arange(0.0, 3.0, 0.1)]
        write_trial_bag(_bag(run, 1), 1, R, R - E_LFFC, DT, u_fb=0.01 * np.ones(N),
                        u_lffc=0.2 * np.cos(T), lffc_parameters=pars, start_ns=2 * 10**18)
        errors[1] = E_LFFC
        k = 2
    for e in (E_ILC1, E_ILC2):
        write_trial_bag(_bag(run, k), k, R, R - e, DT, delta_u=du, next_delta_u=du,
                        start_ns=(k + 1) * 10**18)
        errors[k] = e
        k += 1
    if params:
        (run / 'params.yaml').write_text(
            'experiment: {name: synthetic}\n'
            'paper_setup: {is_paper: true, differences: []}\n'
            'nodes:\n  slider_sim: {mass_kg: 0.3, motor_constant_n_per_a: 5.7, '
            'viscous_friction_ns_per_m: 3.0, coulomb_friction_n: 0.5, '
            'disturbance_force_n: 2.0, disturbance_start_s: 2.0}\n')
    return errors


def _trial_rows(md: str) -> dict[int, list[str]]:
    rows = {}
    section = md.split('## Trials', 1)[1]
    for line in section.splitlines():
        m = re.match(r'\|\s*(\d+)\s*\|', line)
        if m:
            rows[int(m.group(1))] = [c.strip() for c in line.strip('|').split(' | ')]
    return rows


def _paper_rows(md: str) -> list[str]:
    section = md.split('## Paper vs measured', 1)[1].split('##', 1)[0]
    return [line for line in section.splitlines() if line.startswith('| ') and 'Fig' in line]


def test_report_numbers_phases_and_figures(tmp_path: Path) -> None:
    run = tmp_path / 'run'
    errors = _make_run(run)
    path = report.build_report(run)
    assert path == run / 'report' / 'report.md'
    md = path.read_text()

    rows = _trial_rows(md)
    assert sorted(rows) == [0, 1, 2, 3]
    phases = {k: rows[k][1] for k in rows}
    assert phases == {0: 'pd', 1: 'lffc', 2: 'ilc', 3: 'ilc'}
    for k, e in errors.items():
        max_e, rms, eps = _figures(e)
        got = [float(x) for x in rows[k][2:5]]
        assert got == pytest.approx([max_e, rms, eps], rel=1e-6), k
        assert rows[k][5:7] == [str(N + 1), str(N)]  # states, commands

    paper = _paper_rows(md)
    assert len(paper) == 4
    pd_row, lffc_row, ilc_row, iters_row = paper
    assert f'{_figures(E_PD)[0]:.3e}' in pd_row and '**PASS**' in pd_row
    assert f'{_figures(E_LFFC)[0]:.3e}' in lffc_row and '**PASS**' in lffc_row
    assert f'{_figures(E_ILC2)[0]:.3e}' in ilc_row and 'k = 3' in ilc_row
    assert '**PASS**' in ilc_row
    assert '2 ILC iterations' in iters_row and 'k = 3' in iters_row  # k=2 is 6e-4 > 2e-4
    assert 'Disturbance start t = 2 s (params.yaml' in md
    assert 'Ideal (params.yaml): a_m = 0.05263' in md

    out = run / 'report'
    for name in ('fig6_pd_only.png', 'fig7_lffc_pd.png', 'fig7b_lffc_parameters.png',
                 'fig8_ilc.png', 'fig9_last_iteration_error.png', 'learning_curve.png'):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000, name
        assert f']({name})' in md
    # the error is computed from the bag (no summary.json, no params needed)
    assert not (run / 'summary.json').exists()


def test_fail_rows_no_lffc_summary_override_and_default_disturbance(tmp_path: Path) -> None:
    run = tmp_path / 'run'
    write_trial_bag(_bag(run, 0), 0, R, R - 9e-3 * np.sin(2 * np.pi * T), DT)
    # trial 1: the plan's LFFC phase in its trial data, though the bag has no LFFC
    # parameters; trial 2: ILC in its trial data, which wins over summary.json
    write_trial_bag(_bag(run, 1), 1, R, R - 5e-4 * np.sin(2 * np.pi * T), DT,
                    delta_u=np.full(N, 0.1), phase=PHASE_LFFC)
    write_trial_bag(_bag(run, 2), 2, R, R - 3e-4 * np.sin(2 * np.pi * T), DT,
                    delta_u=np.full(N, 0.1))
    (run / 'summary.json').write_text(json.dumps(
        {'name': 'override', 'trials': [{'k': 2, 'phase': 'lffc'}]}))
    (run / 'params.yaml').write_text('paper_setup: {is_paper: true, differences: []}\n')
    md = report.build_report(run, tmp_path / 'out').read_text()
    assert md.startswith('# ilc-motion report: override')
    rows = _trial_rows(md)
    assert [rows[k][1] for k in (0, 1, 2)] == ['pd', 'lffc', 'ilc']
    pd_row, lffc_row, ilc_row, iters_row = _paper_rows(md)
    assert '**FAIL**' in pd_row            # 9e-3 > 7e-3
    assert '**PASS**' in lffc_row          # 5e-4 < 3e-3 (the trial data says k = 1 is LFFC)
    assert '**FAIL**' in ilc_row and '**FAIL**' in iters_row
    assert 'not reached in 1 iterations' in iters_row
    assert 'default (paper' in md and 'outside the trial' in md
    assert (tmp_path / 'out' / 'fig9_last_iteration_error.png').read_bytes()[:8] == PNG_MAGIC
    assert not (tmp_path / 'out' / 'fig7b_lffc_parameters.png').exists()


@pytest.mark.parametrize('params', [
    'experiment: {name: heavier}\npaper_setup: {is_paper: false, differences: '
    '["slider_sim.mass_kg = 0.39 (paper: 0.3)"]}\n', None], ids=['other', 'unknown'])
def test_other_experiments_are_not_judged_against_the_paper(tmp_path: Path,
                                                            params: str | None) -> None:
    """A run that is not the paper's experiment (or says nothing about it) gets its
    figures, the differences, and no PASS/FAIL, no paper bound.
    """
    run = tmp_path / 'run'
    _make_run(run, params=False)
    if params is not None:
        (run / 'params.yaml').write_text(params)
    md = report.build_report(run).read_text()
    assert '## Paper vs measured' not in md and 'PASS' not in md and 'FAIL' not in md
    assert '(paper: <' not in md
    section = md.split('## Measured figures', 1)[1].split('##', 1)[0]
    assert 'without judging them against the paper' in section
    assert ('`slider_sim.mass_kg = 0.39 (paper: 0.3)`' in section) == (params is not None)
    assert f'{_figures(E_PD)[0]:.3e}' in section and f'{_figures(E_ILC2)[0]:.3e}' in section
    for name in ('fig6_pd_only.png', 'fig8_ilc.png', 'learning_curve.png'):
        assert (run / 'report' / name).read_bytes()[:8] == PNG_MAGIC


def _truncate_mcap(bag: Path) -> None:
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])


def test_broken_bags_are_named_and_skipped(tmp_path: Path, capsys) -> None:
    run = tmp_path / 'run'
    errors = _make_run(run, lffc=False, params=False)   # trials 0, 1, 2
    _truncate_mcap(_bag(run, 1))
    (_bag(run, 2) / 'metadata.yaml').unlink()
    (run / 'bags' / 'trial_0003').mkdir()              # empty folder
    assert report.main([str(run)]) == 0
    md = (run / 'report' / 'report.md').read_text()
    bad = md.split('## Unreadable bags', 1)[1].split('##', 1)[0]
    assert '`trial_0001`' in bad and '`trial_0002`' in bad and '`trial_0003`' in bad
    assert 'metadata.yaml missing' in bad
    assert '**3 unreadable**' in md
    rows = _trial_rows(md)
    assert sorted(rows) == [0]
    assert float(rows[0][2]) == pytest.approx(_figures(errors[0])[0], rel=1e-6)
    err = capsys.readouterr().err
    assert 'trial_0001' in err and 'Traceback' not in err


def test_worker_processes_read_the_same_run(tmp_path: Path, monkeypatch) -> None:
    """load_run on 2 worker processes = in this process: trials in order, the same
    figures and arrays, the same unreadable bags and reasons.
    """
    monkeypatch.setattr(report_workers, 'PARALLEL_MIN_BYTES', 0)  # small bags: workers all the same
    run = tmp_path / 'run'
    _make_run(run)                                     # trials 0 .. 3
    _truncate_mcap(_bag(run, 2))
    (run / 'bags' / 'trial_0004').mkdir()              # empty folder
    here, there = report_load.load_run(run, workers=1), report_load.load_run(run, workers=2)
    assert [t.k for t in there.trials] == [t.k for t in here.trials] == [0, 1, 3]
    for a, b in zip(here.trials, there.trials):
        assert (a.phase, a.max_abs_error_m, a.states, a.commands) == \
            (b.phase, b.max_abs_error_m, b.states, b.commands)
        np.testing.assert_array_equal(a.e, b.e)
        assert (a.lffc is None) == (b.lffc is None)
    assert [(b.path, b.reason) for b in there.bad] == [(b.path, b.reason) for b in here.bad]
    assert [b.path.name for b in here.bad] == ['trial_0002', 'trial_0004']


def test_worker_processes_write_the_same_report(tmp_path: Path, monkeypatch) -> None:
    """build_report on 2 worker processes (bags read, one-trial figures drawn there)
    writes the same report.md and the same PNG bytes as in this process; bags smaller
    than PARALLEL_MIN_BYTES start no worker.
    """
    monkeypatch.setattr(report_workers, 'PARALLEL_MIN_BYTES', 0)
    run = tmp_path / 'run'
    _make_run(run)
    here = report.build_report(run, tmp_path / 'here', workers=1).parent
    there = report.build_report(run, tmp_path / 'there', workers=2).parent
    names = sorted(p.name for p in here.iterdir())
    assert names == sorted(p.name for p in there.iterdir()) and len(names) == 7, names
    assert (here / 'report.md').read_text().replace(str(here), '') == \
        (there / 'report.md').read_text().replace(str(there), '')
    for name in names:
        assert (here / name).read_bytes() == (there / name).read_bytes(), name

    monkeypatch.setattr(report_workers, 'PARALLEL_MIN_BYTES', 1 << 40)
    started = []
    monkeypatch.setattr(report_workers.Workers, '_executor', lambda self: started.append(1))
    report.build_report(run, tmp_path / 'small', workers=2)
    assert not started


def test_bag_with_missing_states(tmp_path: Path) -> None:
    """States lost by the recorder: the trial data stands in when the bag has it
    (flagged), else the bag is named unreadable and skipped.
    """
    run = tmp_path / 'run'
    write_trial_bag(_bag(run, 0), 0, R, R - E_PD, DT)
    write_trial_bag(_bag(run, 1), 1, R, R - E_ILC1, DT, delta_u=np.ones(N), n_states=100)
    write_trial_bag(_bag(run, 2), 2, R, R - E_ILC2, DT, delta_u=np.ones(N), n_states=100,
                    trial_data=False)
    md = report.build_report(run).read_text()
    bad = md.split('## Unreadable bags', 1)[1].split('##', 1)[0]
    assert '`trial_0002`' in bad and 'have no state' in bad and 'trial_0001' not in bad
    rows = _trial_rows(md)
    assert sorted(rows) == [0, 1]
    assert rows[0][-1] == 'states' and rows[1][-1] == 'trial data'
    assert rows[1][5:7] == ['100 ⚠', '100 ⚠']
    assert float(rows[1][2]) == pytest.approx(_figures(E_ILC1)[0], rel=1e-6)
    assert 'error taken from ilc/trial_data' in md.split('## Notes', 1)[1]


@pytest.mark.parametrize('case', ['missing', 'no_bags', 'all_bad'])
def test_cli_errors_exit_1_without_traceback(tmp_path: Path, case: str) -> None:
    run = tmp_path / 'run'
    if case == 'no_bags':
        (run / 'bags').mkdir(parents=True)
    elif case == 'all_bad':
        write_trial_bag(_bag(run, 0), 0, R, R - E_PD, DT)
        _truncate_mcap(_bag(run, 0))
    proc = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'build_report.py'), str(run)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr
    expected = {'missing': 'does not exist', 'no_bags': 'no trial bags',
                'all_bad': 'trial_0000'}[case]
    assert expected in proc.stderr
    assert 'error: ' in proc.stderr


def test_unlearnable_start_error_is_named(tmp_path: Path) -> None:
    """A reference that does not start at rest: the last ILC trial's error at the start
    (first 0.2 s) is reported apart from the rest of the trial.
    """
    run = tmp_path / 'run'
    e_start = np.where(T < 0.2, 3.0e-3 * np.exp(-T / 0.05), 0.0) + 2.0e-6 * np.sin(2 * np.pi * T)
    write_trial_bag(_bag(run, 0), 0, R, R - E_PD, DT)
    write_trial_bag(_bag(run, 1), 1, R, R - e_start, DT, delta_u=np.full(N, 0.1))
    (run / 'summary.json').write_text(json.dumps(
        {'name': 'start', 'reference_start': {
            'at_rest': False, 'problems': ['ṙ(0) = 0.628319 m/s is not 0']}}))
    md = report.build_report(run).read_text()
    rest = float(np.max(np.abs(e_start[T >= 0.2])))
    assert ("the reference does not start at the plant's initial state (ṙ(0) = 0.628319 m/s "
            'is not 0); max|e| over the first 0.2 s = 3.000e-03 m') in md
    assert f'{rest:.3e} m over the rest' in md
    # a reference at rest with its largest error later: no such sentence
    plain = tmp_path / 'plain'
    _make_run(plain)
    assert 'Start of the trial' not in report.build_report(plain).read_text()


def test_excitation_trials_have_their_phase_and_the_ilc_figures_skip_them(
        tmp_path: Path) -> None:
    """A model-free run: the EXCITATION trial after the last ILC trial (its error
    deliberately perturbed, here the smallest) is in the trial table as 'excitation',
    counted apart, and the ILC figures of merit use the last ILC trial.
    """
    from ilc_motion_common.array_codec import PHASE_EXCITATION
    run = tmp_path / 'run'
    _make_run(run)
    e_exc = 1.0e-5 * np.sin(2.0 * np.pi * T)
    du = 0.1 * np.sin(2.0 * np.pi * T)
    write_trial_bag(_bag(run, 4), 4, R, R - e_exc, DT, delta_u=du, next_delta_u=du,
                    start_ns=5 * 10**18, phase=PHASE_EXCITATION)
    md = report.build_report(run).read_text()
    rows = _trial_rows(md)
    assert rows[4][1] == 'excitation' and rows[3][1] == 'ilc'
    assert '2 ILC, 1 excitation (model-free law' in md
    ilc_row = _paper_rows(md)[2]
    assert f'{_figures(E_ILC2)[0]:.3e}' in ilc_row and 'k = 3' in ilc_row
    assert (run / 'report' / 'learning_curve.png').read_bytes()[:8] == PNG_MAGIC
