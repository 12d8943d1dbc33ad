"""The saturated move (scripts/config/saturated_move.yaml: 0.1 s printer moves, a 3 A
drive) over ROS, shortened to 1 s trials and 3 ILC iterations: the constrained law
never commands a feed-forward beyond the limit, keeps the total current u_fb + u_ff
within 2 % of it (its model predicts the PD's reply without the Coulomb friction and
the drive's clip), and ends with a lower max|e| than the clipped norm_optimal law,
which asks the drive for far more than it gives.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from short_runs import short_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
SATURATED = ROOT / 'scripts' / 'config' / 'saturated_move.yaml'
LIMIT_A = 3.0


def _run(run_dir: Path, law: str) -> list[tuple[float, float, float]]:
    """saturated_move.yaml with 1 s trials, law ``law``; per trial (max|e| [m], peak
    |u_ff| [A], peak |u_fb + u_ff| [A]) from the bags.
    """
    from ilc_motion import bags
    orch = short_run(SATURATED, run_dir, law, iterations=3)
    assert [r.k for r in orch.results] == [0, 1, 2, 3] and orch.events == []
    out = []
    for res in orch.results:
        s = bags.read_trial(run_dir / 'bags' / f'trial_{res.k:04d}').signals
        out.append((float(np.max(np.abs(s['e']))), float(np.max(np.abs(s['u_ff']))),
                    float(np.max(np.abs(s['u_fb'] + s['u_ff'])))))
    return out


def test_the_constrained_law_keeps_the_limit_and_beats_the_clipped_one(tmp_path) -> None:
    constrained = _run(tmp_path / 'constrained', 'constrained')
    clipped = _run(tmp_path / 'clipped', 'norm_optimal')
    print('constrained', constrained, '\nclipped', clipped)
    assert constrained[0][2] > 1.3 * LIMIT_A          # the PD trial alone asks for more
    for k, (_, ff, _total) in enumerate(constrained[1:], 1):
        assert ff <= LIMIT_A + 1e-9, f'trial {k}: feed-forward {ff:.4f} A'
    assert constrained[-1][2] <= 1.02 * LIMIT_A, constrained[-1]
    assert clipped[-1][2] > 1.1 * LIMIT_A, clipped[-1]
    assert constrained[-1][0] < 0.7 * clipped[-1][0], (constrained[-1], clipped[-1])
