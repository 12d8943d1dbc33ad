"""learn_from_bag with the laws of issue 27 and on this project's own trial bags: what
makes sense runs, what does not is one line and exit 2.
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip('rosbags')

from ilc_controller.laws import make_law, settings_from_params  # noqa: E402
from ilc_controller.learner_params import PARAMETERS  # noqa: E402
from ilc_motion.synthetic import write_trial_bag  # noqa: E402

from test_jtc_learn_from_bag import G, run_trial, trial_bag  # noqa: E402

SLIDER = 'rigid_slider: {}\npd: {kp_a_per_m: 207.8, kd_as_per_m: 4.10}\n'


@pytest.fixture(scope='module')
def learn_from_bag(load_script) -> ModuleType:
    return load_script('learn_from_bag')


def test_constrained_on_a_jtc_bag_needs_a_limit(learn_from_bag: ModuleType, tmp_path: Path,
                                                capsys) -> None:
    _, traj, states = run_trial()
    bag = trial_bag(tmp_path, traj, states)
    model = tmp_path / 'slider.yaml'
    model.write_text(SLIDER)
    law = ['--law', 'constrained', '--model-file', str(model)]
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'a')] + G + law) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'needs a limit' in err[0]
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'b')] + G + law
                               + ['--constrained-rate-limit-a-per-s', '2000']) == 0
    du = np.load(tmp_path / 'b.npy')
    assert np.max(np.abs(np.diff(du, axis=1))) <= 2000 * 1e-3 * (1 + 1e-4)


def _own_bag(tmp_path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    n, dt = 400, 1e-3
    t = np.arange(n) * dt
    r = 0.05 * (1 - np.cos(2 * np.pi * t / (n * dt)))
    y = np.concatenate([[0.0], r[:-1]]) * 0.97
    u_fb = 207.8 * (r - y)
    return write_trial_bag(tmp_path / 'trial_0000', 0, r, y, dt, u_fb=u_fb), r, y


def test_a_trial_bag_of_this_project_is_learned_by_ilc_learners_law(
        learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    bag, r, y = _own_bag(tmp_path)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'next')]) == 0
    assert "ilc_learner's defaults" in capsys.readouterr().out
    params = {s.name: s.default for s in PARAMETERS}
    law = make_law('pd_type', settings_from_params('pd_type', params), None, 1e-3,
                   params['current_limit_a'])
    from ilc_motion.bags import read_trial
    signals = read_trial(bag).joint_signals('slider')
    want = law.update(np.zeros(r.size), signals)
    got = np.load(tmp_path / 'next.npy')
    assert got.shape == (1, r.size) and np.max(np.abs(want)) > 0.1
    np.testing.assert_allclose(got[0], want, rtol=0, atol=1e-12)
    assert (tmp_path / 'next.csv').read_text().splitlines()[0] == 't_s,slider_A'


def test_a_trial_bag_refuses_jtc_gains_and_a_model_law_without_a_model(
        learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    bag, _, _ = _own_bag(tmp_path)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'a')] + G) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'no JTC gains apply' in err[0]
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'b'),
                                '--law', 'mimo_norm_optimal']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'model' in err[0]


def test_a_mimo_law_on_a_one_joint_trial_bag_is_the_lti_law(
        learn_from_bag: ModuleType, tmp_path: Path, capsys) -> None:
    """One joint: mimo_norm_optimal on the model file's LTI loop, as the learner runs it."""
    from ilc_controller.laws import MimoNormOptimalSettings, model_from_file
    from ilc_motion.bags import read_trial
    bag, r, _ = _own_bag(tmp_path)
    model = tmp_path / 'slider.yaml'
    model.write_text(SLIDER)
    assert learn_from_bag.main([str(bag), '--out', str(tmp_path / 'next'), '--law',
                                'mimo_norm_optimal', '--model-file', str(model)]) == 0
    assert 'law mimo_norm_optimal' in capsys.readouterr().out
    params = {s.name: s.default for s in PARAMETERS}
    law = make_law('mimo_norm_optimal', MimoNormOptimalSettings(),
                   model_from_file('mimo_norm_optimal', model, 1e-3), 1e-3,
                   params['current_limit_a'])
    want = law.update(np.zeros(r.size), read_trial(bag).joint_signals('slider'))
    got = np.load(tmp_path / 'next.npy')
    assert np.max(np.abs(want)) > 0.1
    np.testing.assert_allclose(got[0], want, rtol=0, atol=1e-12)
