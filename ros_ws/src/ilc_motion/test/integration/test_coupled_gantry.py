"""The coupled gantry (scripts/config/gantry_coupled.yaml: 7 % force coupling, no Coulomb
friction) over ROS with the MIMO law: the run writes the coupled model file of its own
joints and coupling, the learner runs one mimo_norm_optimal law over both joints, and
each joint's error after 1 and 2 ILC iterations is below half the decoupled
norm_optimal's (which learns the coupling only as a repeating disturbance, one
iteration late).
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from ilc_motion.orchestrator import Orchestrator  # noqa: E402
from short_runs import short_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
COUPLED = ROOT / 'scripts' / 'config' / 'gantry_coupled.yaml'
JOINTS = ('gantry_x', 'gantry_y')


def _run(run_dir: Path, law: str) -> Orchestrator:
    """gantry_coupled.yaml with 1 s trials, law ``law``: trial 0 (PD), 1 and 2 (ILC)."""
    return short_run(COUPLED, run_dir, law, iterations=2)


def test_the_mimo_law_beats_the_decoupled_law_on_both_joints(tmp_path: Path) -> None:
    from ilc_model.coupled_file import coupled_joint_names, read_coupled
    mimo = _run(tmp_path / 'mimo', 'mimo_norm_optimal')
    doc = read_coupled(tmp_path / 'mimo' / 'design_model.yaml')
    assert coupled_joint_names(doc) == JOINTS
    assert doc['force_coupling'] == [0.0, 0.07, 0.07, 0.0]
    decoupled = _run(tmp_path / 'decoupled', 'norm_optimal')
    for orch in (mimo, decoupled):
        assert [r.k for r in orch.results] == [0, 1, 2] and orch.events == []
    table = {}
    for k in (1, 2):
        for joint in JOINTS:
            got = mimo.results[k].max_abs_error_per_joint_m[joint]
            ref = decoupled.results[k].max_abs_error_per_joint_m[joint]
            table[(k, joint)] = (got, ref)
    print(table)
    for (k, joint), (got, ref) in table.items():
        assert got < 0.5 * ref, f'iteration {k}, {joint}: MIMO {got:.3e} m, decoupled {ref:.3e} m'
    # the same PD trial: the difference is the law
    assert mimo.results[0].max_abs_error_m == pytest.approx(
        decoupled.results[0].max_abs_error_m, rel=1e-12)
