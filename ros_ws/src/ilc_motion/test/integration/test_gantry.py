"""The two-axis gantry (scripts/config/gantry_xy.yaml) over ROS, in lockstep, against the
numpy closed loop: every trial of the orchestrated run (PD, LFFC, ILC) equals
``ilc_controller.closed_loop.run_trial`` of the same plant (both joints, force
coupling) and controller, built from the run's effective parameters with the nodes'
own builders, with the Δu the learner sent; and the learning lowers each joint's error.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion.experiment import ExperimentConfig  # noqa: E402
from ilc_motion.orchestrator import Orchestrator  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
GANTRY = ROOT / 'scripts' / 'config' / 'gantry_xy.yaml'
DURATION_S = 2.0


def _short_gantry(run_dir: Path) -> Orchestrator:
    """gantry_xy.yaml with 2 s trials (both joints' disturbance from 1.5 s), trials
    0 (PD), 1 (LFFC), 2 and 3 (ILC).
    """
    from rich.console import Console
    config = ExperimentConfig.from_yaml(GANTRY)
    config.iterations = 3
    config.trial_timeout_s = 30.0
    config.ready_timeout_s = 30.0
    config.nodes['trajectory_server']['duration_s'] = DURATION_S
    config.nodes['slider_sim']['disturbance_start_s'] = 1.5
    orch = Orchestrator(config, run_dir=run_dir, console=Console(width=120, highlight=False))
    orch.run()
    return orch


def test_gantry_trials_equal_the_numpy_closed_loop(tmp_path: Path) -> None:
    from ilc_controller.closed_loop import run_trial
    from ilc_controller.pd_controller_params import build_trial_controller
    from ilc_controller.trial_record import Phase
    from ilc_motion import bags
    from slider_sim.sim_params import build_simulation
    from trajectory_server.trajectory_server_node import build_joint_references

    run = tmp_path / 'run'
    orch = _short_gantry(run)
    joints = ('gantry_x', 'gantry_y')
    assert [r.k for r in orch.results] == [0, 1, 2, 3]
    assert orch.incomplete_bags == [] and orch.events == []
    eff = orch.effective_params
    assert tuple(eff['slider_sim']['joint_names']) == joints
    sim = build_simulation(eff['slider_sim'])
    ref, _ = build_joint_references(eff['trajectory_server'])
    controller = build_trial_controller(eff['pd_controller'])   # one, as the node's
    phases = {'pd': Phase.PD, 'lffc': Phase.LFFC, 'ilc': Phase.ILC}
    for res in orch.results:
        bag = run / 'bags' / f'trial_{res.k:04d}'
        trial = bags.read_trial(bag)
        assert trial.joint_names == joints
        delta_u = bags.read_feedforward(bag)[res.k]          # Δu_k as the learner sent it
        assert delta_u.shape == (2, ref.n)
        twin = run_trial(sim, controller, ref, delta_u, res.k, phases[res.phase]).signals
        for name in ('r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u'):
            assert trial.signals[name].shape == (2, ref.n), name
            np.testing.assert_allclose(trial.signals[name], twin[name], rtol=0, atol=1e-12,
                                       err_msg=f'trial {res.k} {name}')
        # the bag's states are the trial data's, joint by joint
        err = bags.error_from_bag(bag)
        np.testing.assert_array_equal(err.y, trial.signals['y'])
        # summary: the overall max|e| is the largest joint's
        assert res.max_abs_error_m == max(res.max_abs_error_per_joint_m.values())
        assert set(res.max_abs_error_per_joint_m) == set(joints)
    # the coupling acts: joint y's PD trial differs from y alone without it
    alone = build_simulation({**eff['slider_sim'], 'force_coupling': []})
    y_alone = run_trial(alone, build_trial_controller(eff['pd_controller']), ref,
                        np.zeros((2, ref.n)), 0, Phase.PD).signals['y']
    pd_trial = bags.read_trial(run / 'bags' / 'trial_0000')
    assert np.max(np.abs(pd_trial.signals['y'][1] - y_alone[1])) > 1e-6
    # learning lowers every joint's error from the LFFC trial to the second ILC trial
    lffc, last = orch.results[1], orch.results[3]
    for joint in joints:
        assert last.max_abs_error_per_joint_m[joint] < 0.5 * lffc.max_abs_error_per_joint_m[joint]
