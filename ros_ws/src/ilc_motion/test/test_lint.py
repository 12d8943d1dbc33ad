"""The packages' linters as part of the suite: ruff with the rules of ROS 2's ament linters
(flake8 + pep257) over the whole repository, and mypy on the pure maths modules. Their
settings are in pyproject.toml; a finding fails the test with the tool's own report.
"""
from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    """``python -m TOOL ARGS`` in the repository root (the tools are pinned in
    requirements-tools.txt: a missing one fails, it is not skipped).
    """
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ruff_finds_nothing() -> None:
    out = _run('ruff', 'check', '--no-fix', '--output-format', 'concise', '.')
    assert out.returncode == 0, f'ruff check (rules in pyproject.toml):\n{out.stdout}{out.stderr}'


def test_mypy_finds_nothing_in_the_maths_modules() -> None:
    files = tomllib.loads((ROOT / 'pyproject.toml').read_text())['tool']['mypy']['files']
    assert files, 'pyproject.toml lists no files for mypy'
    out = _run('mypy', *files)
    assert out.returncode == 0, f'mypy (settings in pyproject.toml):\n{out.stdout}{out.stderr}'


#: An import that makes a module a ROS adapter (rclpy, ROS messages, the composed host),
#: so mypy need not check it; every other module of the packages is pure and must be.
_ROS_IMPORT = re.compile(
    r'^\s*(?:import rclpy|from rclpy|from (?:ilc_interfaces|sensor_msgs|std_msgs|'
    r'trajectory_msgs|builtin_interfaces|diagnostic_msgs|rosgraph_msgs|rcl_interfaces|'
    r'ilc_composition)\b)', re.M)


def _mypy_covers() -> set[Path]:
    covered: set[Path] = set()
    for entry in tomllib.loads((ROOT / 'pyproject.toml').read_text())['tool']['mypy']['files']:
        path = ROOT / entry
        covered |= set(path.rglob('*.py')) if path.is_dir() else {path}
    return covered


def test_mypy_checks_every_pure_module() -> None:
    """Each package module (not a test, not setup.py) without a ROS import is in mypy's
    ``files``: a new pure module cannot stay unchecked.
    """
    covered = _mypy_covers()
    pure = [p for p in sorted((ROOT / 'ros_ws' / 'src').glob('*/*/**/*.py'))
            if p.parent.name != 'test' and 'test' not in p.relative_to(ROOT).parts[3:-1]
            and p.name != 'setup.py' and not _ROS_IMPORT.search(p.read_text())]
    assert pure, 'no package module found'
    missing = [str(p.relative_to(ROOT)) for p in pure if p not in covered]
    assert missing == [], f'pure modules mypy does not check (pyproject.toml files): {missing}'
