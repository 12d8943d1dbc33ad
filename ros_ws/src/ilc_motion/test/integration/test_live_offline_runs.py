"""learn_from_bag on the bags of this project's own runs is the live ilc_learner: trial
0 of a short coupled-gantry run (mimo_norm_optimal over both joints, on the run's
coupled model file) and of a short saturated move (constrained, the 3 A limit on the
total current) learned offline give the Δu_1 the live learner published, bit for bit
(the u_ff trial 1 applied).
"""
from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion.bags import read_trial  # noqa: E402
from short_runs import short_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
CONFIG = ROOT / 'scripts' / 'config'


@pytest.mark.parametrize('config, law', [('gantry_coupled.yaml', 'mimo_norm_optimal'),
                                         ('saturated_move.yaml', 'constrained')])
def test_the_offline_delta_u_of_a_run_bag_is_the_live_one(load_script, tmp_path: Path,
                                                         config: str, law: str) -> None:
    run = tmp_path / 'run'
    orch = short_run(CONFIG / config, run, law, iterations=1)
    assert [r.k for r in orch.results] == [0, 1] and orch.events == []
    live = read_trial(run / 'bags' / 'trial_0001').signals['u_ff']   # Δu_1 as applied
    assert np.max(np.abs(live)) > 0.1
    tool = load_script('learn_from_bag')
    printed = io.StringIO()     # (not capsys: the run's executor needs the real stderr)
    with contextlib.redirect_stdout(printed):
        rc = tool.main([str(run / 'bags' / 'trial_0000'), '--out', str(tmp_path / 'next'),
                        '--law', law])
    out = printed.getvalue()
    assert rc == 0, out
    assert f'law {law}' in out and 'design_model.yaml' in out
    offline = np.load(tmp_path / 'next.npy')
    assert offline.shape == live.shape
    np.testing.assert_array_equal(offline, live)
    if law == 'constrained':     # the run's 3 A limit, not ilc_learner's default 10 A
        assert np.max(np.abs(offline)) == pytest.approx(3.0, abs=1e-6)
