"""ilc_motion.blas_threads: one BLAS thread unless the user chose a count."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ilc_motion.blas_threads import BLAS_THREAD_VARIABLES, one_blas_thread


def test_unset_or_empty_becomes_one_a_users_choice_stays(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    first, second, *rest = BLAS_THREAD_VARIABLES
    monkeypatch.delenv(first, raising=False)
    monkeypatch.setenv(second, '')
    for name in rest:
        monkeypatch.setenv(name, '4')
    one_blas_thread()
    assert os.environ[first] == '1' and os.environ[second] == '1'
    assert all(os.environ[name] == '4' for name in rest)


_PROBE = """
import importlib.abc, importlib.util, os, sys
seen = {}
class Watch(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == 'numpy' and 'numpy' not in seen:
            seen['numpy'] = os.environ.get('OPENBLAS_NUM_THREADS')
        return None
sys.meta_path.insert(0, Watch())
spec = importlib.util.spec_from_file_location('entry', sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
print(repr(seen.get('numpy', 'numpy not imported')))
"""


@pytest.mark.parametrize('script', ['run_experiment.py', 'soak.py', 'build_report.py',
                                    'analyze_convergence.py'])
def test_the_entry_points_set_it_before_numpy_is_imported(script: str) -> None:
    """Each entry point that runs the orchestrator, the design check or the report has
    OPENBLAS_NUM_THREADS = 1 when numpy is first imported (the variables unset in the
    child's environment): set later, OpenBLAS would already run its thread pool.
    """
    scripts = Path(__file__).resolve().parents[4] / 'scripts'
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    out = subprocess.run([sys.executable, '-c', _PROBE, str(scripts / script)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "'1'", out.stdout
