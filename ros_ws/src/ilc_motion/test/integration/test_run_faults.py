"""Faults of a run driven from outside: bad input files and values, a full disk (a small
tmpfs as the run folder, filled by another process mid-run), a stopped run resumed.

Every case runs scripts/run_experiment.py as a separate process and judges only what a
user sees: the exit code, the one line, the run folder. Trials are 1 s (N = 1000).
docs/ERRORS.md, "A run from outside", lists these cases and their outcomes.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import pytest
import yaml

pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from test_experiment import _decoded, _mcap_file  # noqa: E402
from test_orchestrator_faults import assert_bag_complete, experiment  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
#: A refusal before any node starts comes well within this [s].
REFUSAL_S = 15.0


def _cli(tmp_path: Path, args: list[str], config: dict[str, Any] | str | None = None,
         popen: bool = False) -> Any:
    cmd = [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), *args]
    if config is not None:
        path = tmp_path / 'experiment.yaml'
        path.write_text(config if isinstance(config, str) else yaml.safe_dump(config))
        cmd += ['--config', str(path)]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', COLUMNS='200')
    env.pop('ROS_STATIC_PEERS', None)
    if popen:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)


def _csv(tmp_path: Path, name: str, rows: list[str]) -> Path:
    path = tmp_path / name
    path.write_text('t,position\n' + '\n'.join(rows) + '\n')
    return path


_STEADY = [f'{n * 0.001:.3f},0.0' for n in range(1000)]

BAD_INPUTS = {
    # name: (experiment file text or None, extra args, expected part of the line)
    'nan_in_file': ('name: x\nnodes:\n  pd_controller:\n    kp_a_per_m: .nan\n', [],
                    "experiment.yaml, line 4, column 17: '.nan' is not a finite number"),
    'inf_in_file': ('name: x\nnodes:\n  slider_sim:\n    mass_kg: -inf\n', [],
                    "line 4, column 14: '-inf' is not a finite number"),
    'unknown_top_key': ('name: x\niteratons: 3\n', [],
                        'iteratons: unknown key (did you mean iterations?)'),
    'unknown_node': ('nodes:\n  pd_controler: {}\n', [],
                     'nodes.pd_controler: unknown node (did you mean pd_controller?)'),
    'unknown_parameter': ('nodes:\n  pd_controller:\n    kp: 2E2\n', [],
                          'nodes.pd_controller.kp: unknown parameter (did you mean kp_a_per_m?)'),
    'wrong_type': ('trial_timeout_s: fast\n', [],
                   "trial_timeout_s = 'fast' has type str, expected float"),
    'set_nan': (None, ['--set', 'pd_controller.kp_a_per_m=nan'],
                "--set pd_controller.kp_a_per_m = 'nan' is not a finite number"),
    'storage_dir': ('nodes:\n  ilc_learner:\n    storage_dir: /elsewhere\n', [],
                    'ilc_learner.storage_dir belongs to the run folder'),
    'csv_nan': ('csv', ['0.000,0', '0.001,nan', *_STEADY[2:]],
                "row 3: column 'position': not finite: 'nan'"),
    'csv_not_increasing': ('csv', ['0.000,0', '0.002,0', '0.001,0', *_STEADY[3:]],
                           'row 4: time is not increasing (0.002 -> 0.001)'),
    'csv_missing': ('csv', None, 'cannot open reference file: No such file or directory'),
}


@pytest.mark.parametrize('case', sorted(BAD_INPUTS))
def test_a_bad_input_is_refused_before_any_node_with_exit_2(tmp_path: Path, case: str) -> None:
    text, extra, expected = BAD_INPUTS[case]
    run = tmp_path / 'run'
    if text == 'csv':   # a reference file: the experiment names it
        path = tmp_path / 'ref.csv'
        if extra is not None:
            path = _csv(tmp_path, 'ref.csv', extra)
        text = yaml.safe_dump({'shared': {'dt_s': 0.001}, 'nodes': {'trajectory_server': {
            'profile': 'csv', 'csv_path': str(path), 'duration_s': 1.0}}})
        extra = []
    t0 = time.monotonic()
    out = _cli(tmp_path, ['--run-dir', str(run), *extra], text)
    took = time.monotonic() - t0
    assert out.returncode == 2, out.stdout + out.stderr
    assert expected in out.stdout, out.stdout
    assert 'Traceback' not in out.stdout + out.stderr
    assert 'numpy' not in out.stdout and 'np.float64' not in out.stdout
    assert not run.exists(), 'a run folder was made: the nodes were about to start'
    assert took < REFUSAL_S


# -- a full disk ------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 20 MB tmpfs, unmounted at the end (root only: mount)."""
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root (the unit test test_disk_space covers '
                    'the same path with a writer that raises ENOSPC)')
    mount = tmp_path / 'disk'
    mount.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=20m', 'tmpfs', str(mount)],
                   check=True)
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


def _fill(mount: Path, leave_bytes: int) -> None:
    """Fill ``mount`` from another process, leaving about ``leave_bytes`` free."""
    free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
    subprocess.run(['fallocate', '-l', str(max(4096, free - leave_bytes)),
                    str(mount / 'filler')], check=True)


def _no_empty_files(folder: Path) -> None:
    empty = [p for p in folder.rglob('*') if p.is_file() and p.stat().st_size == 0]
    assert not empty, f'0-byte files: {empty}'


def test_a_run_too_big_for_its_disk_is_refused_before_it_starts(
        tmp_path: Path, small_disk: Path) -> None:
    run = small_disk / 'run'
    out = _cli(tmp_path, ['--run-dir', str(run)], experiment(iterations=40))
    assert out.returncode == 5, out.stdout
    line = [ln for ln in out.stdout.splitlines() if ln.startswith('error:')]
    assert len(line) == 1 and f'run folder {run}' in line[0], out.stdout
    assert 'need about' in line[0] and 'MB free' in line[0]
    assert not run.exists()


def test_a_disk_filled_mid_run_stops_it_with_exit_5_and_readable_bags(
        tmp_path: Path, small_disk: Path) -> None:
    run = small_disk / 'run'
    proc = _cli(tmp_path, ['--run-dir', str(run)], experiment(iterations=6), popen=True)
    try:
        # fill the disk from outside while trial 2 is being recorded
        wait_until(lambda: (run / 'bags' / 'trial_0002').is_dir() or proc.poll() is not None,
                   120.0, poll_s=0.005, what='trial 2 started')
        assert proc.poll() is None, proc.communicate()[0]
        _fill(small_disk, leave_bytes=64 * 1024)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 5, out
    errors = [ln for ln in out.splitlines() if ln.startswith('error:')]
    assert len(errors) == 1 and 'disk full' in errors[0] and str(run) in errors[0], out
    assert 'bytes free' in errors[0]
    assert 'Traceback' not in out
    bags = sorted(p.name for p in (run / 'bags').iterdir())
    assert bags[:2] == ['trial_0000', 'trial_0001'], bags
    done = json.loads((run / 'summary.json').read_text())['trials']
    finished = [row['k'] for row in done]
    assert finished == list(range(len(finished))) and len(finished) >= 2
    for k in finished:   # every finished trial's bag is whole and readable
        assert_bag_complete(run / 'bags' / f'trial_{k:04d}', k)
    assert bags == [f'trial_{k:04d}' for k in finished], 'a partial bag was left'
    _no_empty_files(run)


# -- resume ------------------------------------------------------------------------------

def _rows(run: Path) -> list[dict[str, Any]]:
    return json.loads((run / 'summary.json').read_text())['trials']


def test_a_resumed_run_continues_in_its_folder_like_an_uninterrupted_one(
        tmp_path: Path) -> None:
    whole, part = tmp_path / 'whole', tmp_path / 'part'
    config = experiment(iterations=3)
    assert _cli(tmp_path, ['--run-dir', str(whole), '--no-report'], config).returncode == 0
    first = _cli(tmp_path, ['--run-dir', str(part), '--no-report', '--iterations', '1'],
                 config)
    assert first.returncode == 0, first.stdout
    fewer = _cli(tmp_path, ['--resume', str(part), '--iterations', '0'])
    assert fewer.returncode == 2, fewer.stdout
    assert f'{part} holds trials 0..1 already' in fewer.stdout
    assert 'give --iterations 2 or more' in fewer.stdout
    more = _cli(tmp_path, ['--resume', str(part), '--iterations', '3', '--no-report'])
    assert more.returncode == 0, more.stdout
    assert 'first trial 2 (resumed)' in more.stdout
    rows, rows0 = _rows(part), _rows(whole)
    assert [r['k'] for r in rows] == [0, 1, 2, 3]
    assert [r['max_abs_error_m'] for r in rows] == [r['max_abs_error_m'] for r in rows0]
    learner = yaml.safe_load((part / 'params.yaml').read_text())['nodes']['ilc_learner']
    assert learner['storage_dir'] == str((part / 'learner').resolve())
    for k in range(4):
        assert _decoded(_mcap_file(part / 'bags' / f'trial_{k:04d}'), '/ilc/trial_data')


# -- an orderly stop ---------------------------------------------------------------------

def test_sigint_mid_trial_stops_slider_sim_without_a_fatal_line(tmp_path: Path) -> None:
    import signal
    run = tmp_path / 'run'
    proc = _cli(tmp_path, ['--run-dir', str(run), '--no-report'], experiment(iterations=20),
                popen=True)
    try:   # trial 2's bag is open: slider_sim is busy in its callbacks
        wait_until(lambda: (run / 'bags' / 'trial_0002').is_dir() or proc.poll() is not None,
                   120.0, poll_s=0.005, what='trial 2 started')
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, out
    log = (run / 'logs' / 'slider_sim.log').read_text()
    assert '[FATAL]' not in log and 'Traceback' not in log, log
