"""The packages' linters as part of the suite: ruff with the rules of ROS 2's ament linters
(flake8 + pep257) over the whole repository, and mypy on the pure maths modules. Their
settings are in pyproject.toml; a finding fails the test with the tool's own report.
"""
from __future__ import annotations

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
