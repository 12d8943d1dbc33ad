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

ROOT = Path(__file__).resolve().parents[4]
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
                                    'ilc_controller.convergence', 'ilc_model.simulation',
                                    'ilc_motion.orchestrator'])
def test_the_set_up_byte_compiled_what_runs_import(module: str) -> None:
    """Make's set-up leaves a .pyc beside each module a run imports (venv: setup_venv.sh;
    ros_ws/install and scripts/ilc_motion: the build), so no process compiles it again.
    """
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    assert Path(importlib.util.cache_from_source(spec.origin)).is_file(), spec.origin


def _uv_index_args(config_file: str, env: dict[str, str], *args: str) -> list[str]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith('PIP_')}
    clean.update(PIP_CONFIG_FILE=config_file, **env)
    out = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'uv_index_args.py'), *args],
                         env=clean, capture_output=True, text=True, timeout=60, check=True)
    return out.stdout.split()


def test_uv_gets_the_indexes_pip_is_configured_with(tmp_path: Path) -> None:
    """The configuration of pip → uv's options: PIP_CONFIG_FILE's values (read after the
    machine's files, so it sets every key they might), a PIP_* variable over the file, one
    option per entry of a list value; nothing without any configuration.
    """
    conf = tmp_path / 'pip.conf'
    conf.write_text('[global]\nindex-url = https://pypi.org/simple\n'
                    'extra-index-url = file:///a/simple file:///b/simple\n'
                    'find-links = /wheels\nconstraint = /c.txt\ncert = /certs/ca.crt\n')
    assert _uv_index_args(str(conf), {}) == [
        '--index-url', 'https://pypi.org/simple',
        '--extra-index-url', 'file:///a/simple', '--extra-index-url', 'file:///b/simple',
        '--find-links', '/wheels', '--constraint', '/c.txt']
    assert _uv_index_args(str(conf), {'PIP_FIND_LINKS': '/other /more',
                                      'PIP_INDEX_URL': 'https://mirror/simple'}) == [
        '--index-url', 'https://mirror/simple',
        '--extra-index-url', 'file:///a/simple', '--extra-index-url', 'file:///b/simple',
        '--find-links', '/other', '--find-links', '/more', '--constraint', '/c.txt']
    assert _uv_index_args(str(conf), {}, '--cert') == ['/certs/ca.crt']
    # PIP_CONFIG_FILE=/dev/null: pip reads no configuration file at all
    assert _uv_index_args(os.devnull, {}) == []
    assert _uv_index_args(os.devnull, {}, '--cert') == []


def test_the_venv_holds_the_pinned_version_of_every_package_it_has() -> None:
    """The set-up (uv, or pip when uv fails) installed constraints.txt's versions, pip's
    and (when it could be had) uv's own included. Only for a venv of its own packages (no
    system Jazzy under it, whose packages are the system's versions).
    """
    from importlib.metadata import distributions
    cfg = (Path(sys.prefix) / 'pyvenv.cfg').read_text()
    assert sys.prefix != sys.base_prefix, 'the tests run in the project venv'
    if 'include-system-site-packages = true' in cfg:
        pytest.skip('a venv over a system Jazzy: its packages are the system versions')
    pins = {}
    for line in (ROOT / 'constraints.txt').read_text().splitlines():
        name, sep, version = line.partition('==')
        if sep and not line.startswith('#'):
            pins[name.lower().replace('_', '-')] = version
    installed = {d.metadata['Name'].lower().replace('_', '-'): d.version
                 for d in distributions(path=[p for p in sys.path if 'site-packages' in p])}
    wrong = {name: (installed[name], pin) for name, pin in pins.items()
             if name in installed and installed[name] != pin}
    assert not wrong, wrong
    assert installed['pip'] == pins['pip'] and installed.get('uv', pins['uv']) == pins['uv']
