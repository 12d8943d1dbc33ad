"""The short commands the docs show run as shown (doc_commands.RUN: which, and why not the rest).

They run in the order of RUN, each as one ``bash -euo pipefail`` command, in one scratch
folder that holds the repository's ``scripts``, ``benchmarks``, ``ros_ws`` and ``.venv``
(links), so a command's relative outputs stay out of the repository. The placeholders
are filled with files the test makes: ``BAG`` a one-trial bag of the simulated JTC robot
(scripts/demo_jtc_bag.py), ``runs/<run>`` a run folder of 6 short synthetic trials. Each
command must exit with RUN's code and write every output its options name.
"""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

import doc_commands as dc  # noqa: E402

RUN_DIR = 'runs/synthetic'   # what ``runs/<run>`` stands for here


def _synthetic_run(run: Path) -> None:
    """6 trials of 0.3 s at 1 kHz: the error falls as 1/(k + 1)."""
    from ilc_motion.synthetic import write_trial_bag
    n, dt = 300, 1e-3
    t = np.arange(n) * dt
    r = 0.05 * (1.0 - np.cos(2.0 * np.pi * t / 0.3))
    du = 0.1 * np.sin(2.0 * np.pi * t / 0.3)
    for k in range(6):
        e = 4e-3 * np.sin(2.0 * np.pi * t / 0.3) / (k + 1)
        write_trial_bag(run / 'bags' / f'trial_{k:04d}', k, r, r - e, dt, delta_u=du,
                        next_delta_u=du, start_ns=(k + 1) * 10**18)


def _outputs(text: str) -> list[str]:
    """The files ``text``'s output options name."""
    words = [w for part in dc.simple_commands(text) for w in part]
    return [words[i + 1] for i, w in enumerate(words[:-1]) if w in dc.OUTPUT_OPTIONS]


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """A scratch folder standing in for the repository's root, with BAG and runs/<run>."""
    from ilc_motion.demo_jtc_bag import main as demo_jtc_bag
    work = tmp_path / 'work'
    work.mkdir()
    for name in ('scripts', 'benchmarks', 'ros_ws', '.venv', 'docs'):
        (work / name).symlink_to(dc.ROOT / name)
    assert demo_jtc_bag(['--out', str(work / 'BAG'), '--duration-s', '1']) == 0
    _synthetic_run(work / RUN_DIR)
    return work


def test_the_chosen_commands_of_the_docs_run_as_shown(work: Path, domain_id: int) -> None:
    plan = dc.run_plan(dc.all_commands())
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               COLUMNS='1000', MPLBACKEND='Agg')
    env.pop('ROS_STATIC_PEERS', None)
    failed, timings = [], []
    for text, code, shown in plan:
        script = text.replace('runs/<run>', RUN_DIR)
        start = time.monotonic()
        proc = subprocess.run(['bash', '-euo', 'pipefail', '-c', script], cwd=work, env=env,
                              capture_output=True, text=True, timeout=180)
        timings.append(f'{time.monotonic() - start:5.1f} s  {text}')
        where = ', '.join(c.where for c in shown)
        if proc.returncode != code:
            failed.append(f'{where}: exit {proc.returncode}, not {code}: {text}\n'
                          f'{proc.stdout[-1500:]}\n{proc.stderr[-1500:]}')
        missing = [out for out in _outputs(script) if not (work / out).exists()]
        if missing:
            failed.append(f'{where}: wrote no {missing}: {text}')
    print('\n' + '\n'.join(timings))
    assert not failed, '\n\n'.join(failed)
