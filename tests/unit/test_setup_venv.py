"""scripts/setup_venv.sh --check: which Python PYTHON means, and a venv of another one;
the set-up byte-compiles what runs import.
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / 'scripts' / 'setup_venv.sh'


def _check(python: str, venv: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DISTRO'}
    return subprocess.run(['bash', str(SCRIPT), '--check', python, str(venv)],
                          env=env, capture_output=True, text=True, timeout=60)


def test_a_missing_python_is_refused_by_name(tmp_path: Path) -> None:
    result = _check('python3.999', tmp_path / 'venv')
    assert result.returncode == 1
    assert 'PYTHON=python3.999: no working Python found' in result.stderr


def test_a_path_that_runs_is_accepted(tmp_path: Path) -> None:
    assert _check(sys.executable, tmp_path / 'venv').returncode == 0


def test_a_venv_of_another_python_version_is_refused(tmp_path: Path) -> None:
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    fake = venv / 'bin' / 'python'  # answers like a Python 2.7
    fake.write_text('#!/bin/sh\necho 2.7\n')
    fake.chmod(0o755)
    result = _check(sys.executable, venv)
    assert result.returncode == 1
    assert f'{venv} was made with Python 2.7' in result.stderr


@pytest.mark.parametrize('module', ['numpy', 'scipy.linalg', 'yaml', 'rosbags.rosbag2',
                                    'ilc_controller.convergence', 'slider_sim.plant',
                                    'ilc_motion.orchestrator'])
def test_the_set_up_byte_compiled_what_runs_import(module: str) -> None:
    """Make's set-up leaves a .pyc beside each module a run imports (venv: setup_venv.sh;
    ros_ws/install and scripts/ilc_motion: the build), so no process compiles it again.
    """
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    assert Path(importlib.util.cache_from_source(spec.origin)).is_file(), spec.origin
