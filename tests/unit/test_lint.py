"""The packages' linters as part of the suite: ruff with the rules of ROS 2's ament linters
(flake8 + pep257) over the whole repository, and mypy on the pure maths modules. Their
settings are in pyproject.toml; a finding fails the test with the tool's own report.
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# TEMPORARY: files other branches of issue 8 are rewriting at the same time; their
# findings are listed in the lint branch's report, to be fixed after the merge.
# lead removes after merging typed/trialctl/orch
PENDING = [
    'ros_ws/src/ilc_controller/ilc_controller/pd_controller_node.py',
    'ros_ws/src/ilc_controller/ilc_controller/ilc_learner_node.py',
    'ros_ws/src/slider_sim/slider_sim/slider_sim_node.py',
    'scripts/ilc_motion/orchestrator.py',
    'scripts/ilc_motion/recorder.py',
    'scripts/ilc_motion/bags.py',
    'scripts/ilc_motion/synthetic.py',
    'scripts/ilc_motion/report.py',
    'scripts/analyze_convergence.py',
    'ros_ws/src/ilc_motion_common/ilc_motion_common/array_codec.py',
    'ros_ws/src/ilc_motion_common/ilc_motion_common/messages.py',
    'ros_ws/src/ilc_motion_common/ilc_motion_common/graph_auth.py',
    'ros_ws/src/ilc_motion_common/ilc_motion_common/graph_guard.py',
]
# TEMPORARY, same reason: one line of slider_sim.plant.simulate_closed_loop, which the
# trialctl branch moves to ilc_controller (lead removes after merging typed/trialctl/orch)
PENDING_RUFF_IGNORES = '{"ros_ws/src/slider_sim/slider_sim/plant.py" = ["E501"]}'


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    """``python -m TOOL ARGS`` in the repository root (the tools are pinned in
    requirements-tools.txt: a missing one fails, it is not skipped).
    """
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ruff_finds_nothing() -> None:
    out = _run('ruff', 'check', '--no-fix', '--output-format', 'concise',
               '--extend-exclude', ','.join(PENDING),
               '--config', f'lint.extend-per-file-ignores = {PENDING_RUFF_IGNORES}', '.')
    assert out.returncode == 0, f'ruff check (rules in pyproject.toml):\n{out.stdout}{out.stderr}'


def test_mypy_finds_nothing_in_the_maths_modules() -> None:
    files = tomllib.loads((ROOT / 'pyproject.toml').read_text())['tool']['mypy']['files']
    assert files, 'pyproject.toml lists no files for mypy'
    checked = [f for f in files if f not in PENDING]
    out = _run('mypy', *checked)
    assert out.returncode == 0, f'mypy (settings in pyproject.toml):\n{out.stdout}{out.stderr}'
