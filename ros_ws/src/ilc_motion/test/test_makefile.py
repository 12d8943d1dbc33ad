"""The Makefile's build step: a failed colcon build stops make with its own error.

Runs the real Makefile in a temporary copy of the tree's set-up files, with the
ROS environment wrapper (``ROS_ENV``) replaced by a small script standing in for
colcon, so the test needs neither a venv nor a build (about 0.1 s).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from ilc_motion.phase_timings import MAKE_ID_ENV, SETUP_TIMES_ENV, make_setup_seconds

ROOT = Path(__file__).resolve().parents[4]

FAKE_ENV = """#!/usr/bin/env bash
# stands in for scripts/ros_env.sh: "colcon build" prints a lot, then fails or not;
# "python ..." (make run) prints what make passes on for the phase timings
if [ "$1" = python ]; then
  echo "ILC_SETUP_TIMES=$ILC_SETUP_TIMES"; echo "ILC_MAKE_ID=$ILC_MAKE_ID"; exit 0
fi
for i in $(seq 1 200); do echo "build line $i"; done
if [ -n "${FAKE_COLCON_FAIL:-}" ]; then
  echo "CMake Error: the failing package's own message" >&2
  exit 7
fi
echo "Finished <<< pkg [0.01s]"
"""


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the Makefile with an up-to-date venv stamp and one source file."""
    if shutil.which('make') is None:
        pytest.skip('make is not installed')
    shutil.copy(ROOT / 'Makefile', tmp_path / 'Makefile')
    (tmp_path / 'scripts').mkdir()
    for name in ('requirements.txt', 'requirements-tools.txt', 'constraints.txt', 'pyproject.toml',
                 'scripts/setup_venv.sh', 'scripts/fix_wheel_cmake_paths.py',
                 'scripts/uv_index_args.py'):
        (tmp_path / name).write_text('')  # the venv's prerequisites, older than its stamp
    (tmp_path / 'ros_ws' / 'src' / 'pkg').mkdir(parents=True)
    (tmp_path / 'ros_ws' / 'src' / 'pkg' / 'package.xml').write_text('<package/>')
    (tmp_path / 'ros_ws' / 'install').mkdir()
    fake = tmp_path / 'fake_env.sh'
    fake.write_text(FAKE_ENV)
    fake.chmod(0o755)
    stamp = tmp_path / '.venv' / '.installed'
    stamp.parent.mkdir()
    stamp.touch()
    later = time.time() + 5.0  # newer than every prerequisite: no venv set-up runs
    os.utime(stamp, (later, later))
    return tmp_path


def _make_build(tree: Path, fail: bool, target: str = 'build') -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop('FAKE_COLCON_FAIL', None)
    for name in ('MAKEFLAGS', 'PYTHON', 'ROS_DISTRO', SETUP_TIMES_ENV, MAKE_ID_ENV):
        env.pop(name, None)
    if fail:
        env['FAKE_COLCON_FAIL'] = '1'
    return subprocess.run(
        ['make', '--no-print-directory', target, 'ROS_ENV=./fake_env.sh'],
        cwd=tree, env=env, capture_output=True, text=True, timeout=60)


def _passed_on(stdout: str) -> dict[str, str]:
    """The ILC_* variables the fake run printed (make run's environment)."""
    pairs = (line.partition('=') for line in stdout.splitlines() if line.startswith('ILC_'))
    return {key: value for key, _, value in pairs}


def test_failed_build_stops_make_with_its_error(tree: Path) -> None:
    result = _make_build(tree, fail=True)
    output = result.stdout + result.stderr
    assert result.returncode != 0, output
    assert "the failing package's own message" in output
    assert 'colcon build failed (exit 7)' in output
    assert not (tree / 'ros_ws' / 'install' / '.built').exists(), 'failed build stamped as done'
    # the next make tries again instead of taking the build as done
    assert _make_build(tree, fail=True).returncode != 0


def test_good_build_is_short_and_stamped(tree: Path) -> None:
    result = _make_build(tree, fail=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Finished <<< pkg [0.01s]' in result.stdout
    assert len(result.stdout.splitlines()) <= 5, result.stdout
    assert (tree / 'ros_ws' / 'install' / '.built').exists()
    assert (tree / 'ros_ws' / 'log' / 'make_build.log').read_text().count('build line') == 200


def test_make_run_passes_on_the_set_up_it_ran(tree: Path) -> None:
    """A make run times the set-up steps it runs (here the build; the venv is up to
    date) and passes their times on; a second make run has nothing to do: empty set-up.
    """
    first = _make_build(tree, fail=False, target='run')
    assert first.returncode == 0, first.stdout + first.stderr
    env = _passed_on(first.stdout)
    assert env[SETUP_TIMES_ENV] and env[MAKE_ID_ENV].isdigit(), first.stdout
    env[SETUP_TIMES_ENV] = str(tree / env[SETUP_TIMES_ENV])
    setup = make_setup_seconds(env)
    assert setup is not None and list(setup) == ['build'] and setup['build'] > 0.0

    built = tree / 'ros_ws' / 'install' / '.built'
    after_venv = (tree / '.venv' / '.installed').stat().st_mtime + 1.0  # fixture: future
    os.utime(built, (after_venv, after_venv))
    again = _make_build(tree, fail=False, target='run')
    assert again.returncode == 0, again.stdout + again.stderr
    assert 'colcon' not in again.stdout  # nothing rebuilt
    env2 = _passed_on(again.stdout)
    assert env2[MAKE_ID_ENV] != env[MAKE_ID_ENV]
    assert make_setup_seconds({**env2, SETUP_TIMES_ENV: env[SETUP_TIMES_ENV]}) == {}
