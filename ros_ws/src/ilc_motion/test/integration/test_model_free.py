"""``ilc_learner.law: model_free`` end to end over ROS: the plan alternates EXCITATION and
ILC trials after the LFFC trial, the controller applies the learner's
excitation input, every bag is complete and the RMS error of the ILC trials falls.

Every wait is on an event with a deadline (the run's own), never a fixed sleep.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

from ilc_motion import bags  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]


@pytest.fixture(scope='module')
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s, 6-iteration model-free experiment (trial 1 LFFC), by run_experiment.py."""
    base = tmp_path_factory.mktemp('model_free')
    config = {'name': 'model_free', 'iterations': 6, 'trial_timeout_s': 30.0,
              'ready_timeout_s': 30.0, 'lffc_trials': 1, 'strict_bags': True,
              'nodes': {'trajectory_server': {'profile': 'printer', 'duration_s': 1.0},
                        'slider_sim': {'disturbance_start_s': 0.5}}}
    path = base / 'experiment.yaml'
    path.write_text(yaml.safe_dump(config))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_STATIC_PEERS', None)
    run_dir = base / 'run'
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--config', str(path),
         '--run-dir', str(run_dir), '--set', 'ilc_learner.law=model_free'],
        env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, f'run failed:\n{proc.stdout}\n{proc.stderr}'
    return run_dir


def test_phases_alternate_and_the_ilc_error_falls(run: Path) -> None:
    rows = json.loads((run / 'summary.json').read_text())['trials']
    assert [r['phase'] for r in rows] == ['pd', 'lffc', 'excitation', 'ilc', 'excitation',
                                          'ilc', 'excitation']
    assert all(r['bag_complete'] for r in rows)
    # a gradient law: ‖e‖₂ (the RMS) of the ILC trials, from the LFFC trial's on, falls
    # (max|e| need not, at first)
    rms = [r['rms_error_m'] for r in rows if r['phase'] in ('lffc', 'ilc')]
    assert all(b < a for a, b in zip(rms, rms[1:])), rms
    # the design check studies the model-free law on the run's slider loop (design_study)
    assert 'design OK (model_free: ' in (run / 'convergence.txt').read_text()


def test_excitation_bags_apply_the_learners_excitation_input(run: Path) -> None:
    from ilc_controller.trial_store import TrialStore
    from ilc_motion_common.array_codec import PHASE_EXCITATION, PHASE_ILC
    store = TrialStore(run / 'learner')
    for k in (2, 3, 4, 5, 6):
        bag = bags.open_bag(run / 'bags' / f'trial_{k:04d}')
        kk, data = bags.read_trial_data(bag)
        assert kk == k
        stored = store.load(k)
        assert stored['phase'] == (PHASE_EXCITATION if k % 2 == 0 else PHASE_ILC)
        previous = store.load(k - 1)
        # the excitation trial k applied the learner's Δu_k, computed after trial k - 1
        np.testing.assert_allclose(data['u_ff'], previous['next_delta_u'].reshape(
            data['u_ff'].shape), rtol=0.0, atol=1e-12)
    # the excitation input differs from the Δu of the ILC trial before it
    assert not np.allclose(store.load(3)['next_delta_u'], store.load(3)['u_ff'])
    learner_log = (run / 'logs' / 'ilc_learner.log').read_text()
    assert 'Δu_4 is the excitation input' in learner_log
    summary = json.loads((run / 'summary.json').read_text())
    assert not summary.get('foreign_feedforward_trials')
