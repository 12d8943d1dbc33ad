"""A recorded trial whose first /joint_states sample comes late: 30 ms after the
reference's start, on a bag of the foreign robot (foreign_robot.py beside this file: its
own simulator, gains, ±0.2 ms stamp jitter, 1 % drops, one 50 ms gap). learn_from_bag
refuses it in one line with the bad-input exit code when the missing head is longer than
``--max-gap-s``, and otherwise aligns the samples by their stamps against the
trajectory's start (not by the first sample): the Δu equals the one learned from the
whole recording, the head keeps the Δu_k applied, and the next trial's error falls.
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip('rclpy')      # the bag writer (ilc_motion.bag_writer) imports rclpy
pytest.importorskip('rosbags')

from foreign_robot import JITTERED, MS, START, ForeignRobot  # noqa: E402
from test_jtc_learn_from_bag import reference_rows, trial_bag  # noqa: E402

LATE_MS = 30


@pytest.fixture(scope='module')
def learn_from_bag(load_script) -> ModuleType:
    return load_script('learn_from_bag')


def test_a_trial_that_starts_late(learn_from_bag: ModuleType, tmp_path: Path,
                                  capsys) -> None:
    from ilc_controller.jtc_trial import trial_command
    from ilc_motion.jtc_bags import Trajectory, trajectory_from_yaml
    robot = ForeignRobot(**JITTERED)
    dt, r, rd, rdd = reference_rows()
    cmd = trial_command(['slider'], dt, r, rd, rdd, np.zeros_like(r), release_s=0.2)
    traj = Trajectory(START, 0, ('slider',), np.round(cmd.time_s * 1e9).astype(np.int64),
                      cmd.positions, cmd.velocities, cmd.accelerations, cmd.effort)
    states, peak0 = robot.run(traj, (r[0], rd[0]), seed=0)
    late = [s for s in states if s[0] - START >= LATE_MS * MS]
    assert (late[0][0] - START) / MS > LATE_MS
    gains = ['--jtc-p', str(robot.p), '--jtc-d', str(robot.d),
             '--kd-s', str(robot.mass_kg / robot.d)]
    (tmp_path / 'late').mkdir()
    (tmp_path / 'whole').mkdir()
    late_bag = trial_bag(tmp_path / 'late', traj, late)
    # 30 ms missing > max gap 20 ms (the default): one line, exit 1, nothing written
    refused = tmp_path / 'refused'
    assert learn_from_bag.main([str(late_bag), '--out', str(refused)] + gains) == \
        learn_from_bag.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith('learn_from_bag: error: missing head: the samples start 0.03')
    assert len(err.splitlines()) == 1 and not refused.with_suffix('.npy').exists()
    # a longer max gap: learned, aligned by the stamps
    wide = ['--max-gap-s', '0.06']
    out = tmp_path / 'next'
    assert learn_from_bag.main([str(late_bag), '--out', str(out)] + gains + wide) == 0
    whole = tmp_path / 'whole_next'
    assert learn_from_bag.main([str(trial_bag(tmp_path / 'whole', traj, states)), '--out',
                                str(whole)] + gains + wide) == 0
    du, du_whole = np.load(out.with_suffix('.npy')), np.load(whole.with_suffix('.npy'))
    assert np.max(np.abs(du_whole)) > 1.0                       # N: something learned
    np.testing.assert_allclose(du, du_whole, rtol=0, atol=1e-9)
    assert not du[:, :LATE_MS].any()                # the head keeps Δu_0 = 0
    _, peak1 = robot.run(trajectory_from_yaml(out.with_suffix('.yaml')), (r[0], rd[0]),
                         seed=1)
    assert peak1 < 0.5 * peak0, (peak0, peak1)


def test_a_bag_without_the_trajectory_is_one_line_and_exit_1(learn_from_bag: ModuleType,
                                                             tmp_path: Path, capsys) -> None:
    """Only /joint_states recorded (the commanded trajectory's topic missing)."""
    from test_jtc_learn_from_bag import G, run_trial, write_bag
    _, _, states = run_trial()
    bag = write_bag(tmp_path / 'states_only', None, states)
    out = tmp_path / 'next'
    assert learn_from_bag.main([str(bag), '--out', str(out)] + G) == \
        learn_from_bag.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith('learn_from_bag: error: ') and len(err.splitlines()) == 1, err
    assert 'no /joint_trajectory_controller/joint_trajectory message' in err, err
    assert not out.exists() and not out.with_suffix('.npy').exists()
