"""The JTC stand-in (slider_sim.jtc) against hand computations, and the JTC trial
encoding of the learner (ilc_controller.jtc_trial).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ilc_controller.ilc import ILCSettings
from ilc_controller.learner import LearnerConfig
from ilc_controller.jtc_trial import (EFFORT_LOOKAHEAD_SAMPLES, JTCLearning, delta_u_from_effort,
                                      effort_gain, trial_command, trial_signals)
from ilc_controller.resample import ResampledTrial, ResampleReport
from slider_sim.jtc import JTCGains, JTCStandIn, TrialDisturbance, jtc_effort
from slider_sim.jtc_trajectory import SampledTrajectory, trajectory_from_points
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation

KM = 5.7
MS = 1_000_000


def test_effort_law_by_hand() -> None:
    g = JTCGains(p=1000.0, d=20.0, ff_velocity_scale=0.5)
    # 0.5·0.3 + 2.0 + 1000·0.002 + 20·(−0.1) = 0.15 + 2 + 2 − 2
    assert jtc_effort(g, 0.002, -0.1, 0.3, 2.0) == pytest.approx(2.15, abs=1e-12)


def test_quintic_sampling_reproduces_a_quintic_and_effort_is_linear() -> None:
    def poly(t):
        return t ** 5 - t ** 3, 5 * t ** 4 - 3 * t ** 2, 20 * t ** 3 - 6 * t
    t = np.array([0.0, 0.1, 0.2])
    y, v, a = poly(t)
    traj = SampledTrajectory((t * 1e9).astype(np.int64), y, v, a, effort=[1.0, 3.0, -1.0])
    for ts, eff in ((0.05, 2.0), (0.13, 3.0 - 4.0 * 0.3)):
        p = traj.sample(ts)
        yy, vv, aa = poly(ts)
        assert p.positions[0] == pytest.approx(yy, abs=1e-13)
        assert p.velocities[0] == pytest.approx(vv, abs=1e-12)
        assert p.accelerations[0] == pytest.approx(aa, abs=1e-10)
        assert p.effort[0] == pytest.approx(eff, abs=1e-12)
    last = traj.sample(5.0)    # past the end: the last point, effort included
    assert last.positions[0] == y[-1] and last.effort[0] == -1.0
    # 'none' forwards the segment's next point (a fresh trajectory: sampling is
    # monotonic, as the JTC's)
    fresh = SampledTrajectory((t * 1e9).astype(np.int64), y, v, a)
    assert fresh.sample(0.01, 'none').positions[0] == y[1]


def _sim() -> SliderSimulation:
    return SliderSimulation(LinearFrictionPlant.rigid(), 0.001, 10)


def test_stand_in_update_by_hand() -> None:
    g = JTCGains(p=1000.0, d=20.0, ff_velocity_scale=0.5)
    jtc = JTCStandIn(_sim(), ['slider'], [g], KM)
    traj = SampledTrajectory([0, MS, 2 * MS], [0.0, 0.001, 0.003], [0.0, 1.0, 0.0],
                             effort=[0.0, 4.0, 8.0])
    jtc.set_trajectory(traj)          # header.stamp 0: starts at the next update
    [y0], [v0], [f0] = jtc.update(0, 5 * MS)
    # desired = point 0 (0, 0); next = point 1 (velocity 1, effort 4)
    assert (y0, v0) == (0.0, 0.0)
    assert f0 == pytest.approx(0.5 * 1.0 + 4.0, abs=1e-12)
    ref = _sim()
    ref.step(f0 / KM)                 # effort [N] -> current [A] = F / km
    [y1], [v1], [f1] = jtc.update(1, 6 * MS)
    assert (y1, v1) == ref.measurement()
    # desired = point 1; next = point 2 (velocity 0, effort 8)
    assert f1 == pytest.approx(0.0 + 8.0 + 1000.0 * (0.001 - y1) + 20.0 * (1.0 - v1), abs=1e-9)
    # a late update: the plant ran 3 samples on the held effort f1
    for _ in range(3):
        ref.step(f1 / KM)
    [y4], [v4], _ = jtc.update(4, 9 * MS)
    assert (y4, v4) == ref.measurement()
    assert jtc.missed_samples == 2 and jtc.updates == 3


def test_two_joints_by_hand() -> None:
    """Two joints, each with its own gains, km and plant: joint j's effort is
    ff_j·ṙ_next + effort_next + p_j·e + d_j·ė, its current effort / km_j.
    """
    gx, gy = JTCGains(p=1000.0, d=20.0, ff_velocity_scale=0.5), JTCGains(p=400.0, d=8.0)
    heavy = RigidParams(mass_kg=1.2, motor_constant_n_per_a=4.0)

    def sims():
        return [_sim(), SliderSimulation(LinearFrictionPlant.rigid(heavy), 0.001, 10)]
    jtc = JTCStandIn(sims(), ['x', 'y'], [gx, gy], [KM, 4.0])
    traj = SampledTrajectory([0, MS, 2 * MS], [[0.0, 0.0], [0.001, -0.002], [0.003, -0.004]],
                             [[0.0, 0.0], [1.0, -2.0], [0.0, 0.0]],
                             effort=[[0.0, 0.0], [4.0, -1.0], [8.0, -3.0]])
    jtc.set_trajectory(traj)
    ys, vs, f0 = jtc.update(0, 5 * MS)
    assert (ys, vs) == ([0.0, 0.0], [0.0, 0.0])
    assert f0 == pytest.approx([0.5 * 1.0 + 4.0, -1.0], abs=1e-12)
    ref = sims()
    ref[0].step(f0[0] / KM)
    ref[1].step(f0[1] / 4.0)
    ys, vs, f1 = jtc.update(1, 6 * MS)
    assert (ys[0], vs[0]) == ref[0].measurement() and (ys[1], vs[1]) == ref[1].measurement()
    assert ys[1] < 0.0 < ys[0]   # each joint moved its own way
    assert f1[0] == pytest.approx(8.0 + 1000.0 * (0.001 - ys[0]) + 20.0 * (1.0 - vs[0]),
                                  abs=1e-9)
    assert f1[1] == pytest.approx(-3.0 + 400.0 * (-0.002 - ys[1]) + 8.0 * (-2.0 - vs[1]),
                                  abs=1e-9)


def test_trajectory_validation_mirrors_the_jtc() -> None:
    ctrl = ['x', 'y']
    tfs = [0, MS, 2 * MS]
    pos = [[0.0, 1.0], [0.1, 1.1], [0.2, 1.2]]
    vel = [[0.0, 0.0], [1.0, 2.0], [0.0, 0.0]]
    eff = [[5.0, 6.0]] * 3
    # a permutation is put in the controller's order (sort_to_local_joint_order)
    swapped = [q[::-1] for q in pos]
    t = trajectory_from_points(ctrl, ['y', 'x'], tfs, swapped, [q[::-1] for q in vel],
                               [[]] * 3, [q[::-1] for q in eff])
    np.testing.assert_array_equal(t.pos, pos)
    np.testing.assert_array_equal(t.vel, vel)
    np.testing.assert_array_equal(t.eff, eff)
    assert t.acc is None
    # a subset: refused unless allow_partial_joints_goal; then the other joint holds
    with pytest.raises(ValueError, match=r"joint_names \['y'\] are not the controller's "
                                         r"joints \['x', 'y'\]"):
        trajectory_from_points(ctrl, ['y'], tfs, [[1.0]] * 3, [[0.0]] * 3, [[]] * 3, [[]] * 3)
    t = trajectory_from_points(ctrl, ['y'], tfs, [[1.0], [1.5], [2.0]], [[0.0]] * 3,
                               [[]] * 3, [[2.0]] * 3, current_positions=[0.25, 0.9],
                               allow_partial_joints_goal=True)
    np.testing.assert_array_equal(t.pos, [[0.25, 1.0], [0.25, 1.5], [0.25, 2.0]])
    np.testing.assert_array_equal(t.eff, [[0.0, 2.0]] * 3)
    bad = [
        (dict(joint_names=['x', 'z']), r"\['z'\] not among the controller's joints"),
        (dict(joint_names=['x', 'x']), 'name a joint twice'),
        (dict(positions=[[0.0, 1.0], [0.1], [0.2, 1.2]]), 'point 1 has 1 positions for 2'),
        (dict(effort=[[5.0, 6.0], [5.0], [5.0, 6.0]]), 'point 1 has 1 effort for 2 joints'),
        (dict(velocities=[[0.0, 0.0], [1.0, 2.0], [0.0, 0.5]]),
         "velocity of the last point of joint 'y' is not 0"),
        (dict(time_from_start_ns=[0, MS, MS]), 'points 1 and 2 is not strictly increasing'),
        (dict(start_ns=10 * MS, now_ns=20 * MS), 'ends in the past'),
    ]
    for change, message in bad:
        kw = dict(joint_names=ctrl, time_from_start_ns=tfs, positions=pos, velocities=vel,
                  accelerations=[[]] * 3, effort=eff)
        kw.update(change)
        with pytest.raises(ValueError, match=message):
            trajectory_from_points(ctrl, **kw)


def test_stand_in_holds_the_start_position_without_a_trajectory() -> None:
    jtc = JTCStandIn(_sim(), ['slider'], [JTCGains(1000.0, 20.0)], KM)
    assert jtc.update(0, 0) == ([0.0], [0.0], [0.0])


def test_future_start_and_trajectory_timed_disturbance() -> None:
    dist = TrialDisturbance(2.0, 0.001)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), 0.001, 10, dist)
    jtc = JTCStandIn(sim, ['slider'], [JTCGains(0.0, 0.0)], KM, disturbance=dist)
    jtc.set_trajectory(SampledTrajectory([0, 10 * MS], [0.0, 0.0], start_ns=103 * MS))
    jtc.update(0, 100 * MS)           # start 3 samples ahead
    assert dist.window == pytest.approx((0.003, 0.013))
    assert dist.force_at(0.0039) == 0.0 and dist.force_at(0.0041) == 2.0
    assert dist.force_at(0.0131) == 0.0


def test_trial_command_shifts_the_effort_by_the_lookahead_and_adds_the_release_point() -> None:
    du = np.array([1.0, 2.0, 3.0, 4.0])
    r = np.array([0.0, 0.1, 0.2, 0.2])
    cmd = trial_command(['slider'], 0.001, r, np.ones(4), np.zeros(4), du, release_s=0.2)
    assert EFFORT_LOOKAHEAD_SAMPLES == 1
    assert cmd.effort[:, 0].tolist() == [1.0, 1.0, 2.0, 3.0, 0.0]
    assert cmd.time_s.tolist() == pytest.approx([0.0, 0.001, 0.002, 0.003, 0.203])
    assert cmd.positions[-1, 0] == 0.2 and cmd.velocities[-1, 0] == 0.0
    np.testing.assert_array_equal(delta_u_from_effort(cmd.effort[:4, 0]), [1.0, 2.0, 3.0, 3.0])


def test_stand_in_applies_delta_u_n_during_sample_n() -> None:
    """Through the stand-in (zero gains) the learner's Δu[n] acts over sample n."""
    n = 6
    du = np.array([0.0, 3.0, -1.0, 2.0, 0.5, 0.0])
    cmd = trial_command(['slider'], 0.001, np.zeros(n), np.zeros(n), np.zeros(n), du)
    jtc = JTCStandIn(_sim(), ['slider'], [JTCGains(0.0, 0.0)], KM)
    jtc.set_trajectory(SampledTrajectory(np.arange(n) * MS, cmd.positions, cmd.velocities,
                                         cmd.accelerations, cmd.effort))
    applied = [jtc.update(k, k * MS)[2][0] for k in range(n - 1)]
    assert applied == du[:n - 1].tolist()


def _config(*settings: ILCSettings, joints: tuple[str, ...] = ('slider',)) -> LearnerConfig:
    """A pd_type learner of ``joints`` with ``settings`` (one per joint)."""
    return LearnerConfig('pd_type', tuple(settings), joints, resume=False)


def test_learning_rebuilds_the_pd_output_from_the_error() -> None:
    learn = JTCLearning(_config(ILCSettings(1.0, 0.0, 0, 'feedback')), 0.001, [100.0], [2.0])
    sig = {'r': np.zeros(3), 'y': np.array([0.0, -0.01, 0.0]), 'e': np.array([0.0, 0.01, 0.0]),
           'e_dot': np.array([0.0, 0.5, 0.0])}
    nxt, m, [m0] = learn.update(np.zeros(3), sig)
    np.testing.assert_allclose(nxt, [[0.0, 100 * 0.01 + 2 * 0.5, 0.0]])
    assert m.max_abs_error_m == m0.max_abs_error_m == 0.01
    with pytest.raises(ValueError, match="needs the JTC's gains"):
        JTCLearning(_config(ILCSettings(learning_signal='feedback')), 0.001, [0.0], [0.0])


def test_two_joints_learn_as_two_one_joint_laws() -> None:
    """One law per joint, each with its own settings and JTC gains: the 2-joint
    command, signals and update equal two 1-joint computations.
    """
    rng = np.random.default_rng(5)
    n, dt = 400, 0.001
    t = np.arange(n) * dt
    r = np.vstack([0.05 * np.sin(5 * t), 0.02 * (1 - np.cos(3 * t))])
    rd = np.vstack([0.25 * np.cos(5 * t), 0.06 * np.sin(3 * t)])
    rdd = np.vstack([-1.25 * np.sin(5 * t), 0.18 * np.cos(3 * t)])
    y = r - 1e-3 * rng.standard_normal((2, n))
    v = rd - 1e-2 * rng.standard_normal((2, n))
    du = rng.standard_normal((2, n))
    settings = [ILCSettings(1.0, 0.0128, 1), ILCSettings(0.8, 0.02, 2, q_cutoff_hz=80.0)]
    p, d = [1184.46, 600.0], [23.37, 11.0]
    res = ResampledTrial(t, ('x', 'z'), y, v, ResampleReport())
    both = JTCLearning(_config(*settings, joints=('x', 'z')), dt, p, d)
    sig = trial_signals(r, rd, res, du, dt)
    assert all(sig[k].shape == (2, n) for k in ('r', 'y', 'v', 'e', 'e_dot', 'u_ff'))
    nxt, overall, per_joint = both.update(du, sig)
    cmd = trial_command(['x', 'z'], dt, r, rd, rdd, nxt, release_s=0.2)
    for j in range(2):
        one = JTCLearning(_config(settings[j], joints=('x',)), dt, [p[j]], [d[j]])
        res_j = ResampledTrial(t, ('x',), y[j:j + 1], v[j:j + 1], ResampleReport())
        sig_j = trial_signals(r[j], rd[j], res_j, du[j], dt)
        nxt_j, m_j, _ = one.update(du[j], sig_j)
        np.testing.assert_array_equal(nxt[j], nxt_j[0])
        np.testing.assert_array_equal(sig['u_fb'][j], sig_j['u_fb'][0])
        assert per_joint[j] == m_j
        cmd_j = trial_command(['x'], dt, r[j], rd[j], rdd[j], nxt_j, release_s=0.2)
        for field in ('positions', 'velocities', 'accelerations', 'effort'):
            np.testing.assert_array_equal(getattr(cmd, field)[:, j], getattr(cmd_j, field)[:, 0])
        np.testing.assert_array_equal(delta_u_from_effort(cmd.effort[:n].T)[j],
                                      delta_u_from_effort(cmd_j.effort[:n, 0]))
    assert overall.max_abs_error_m == max(m.max_abs_error_m for m in per_joint)
    with pytest.raises(ValueError, match='give one of each per joint'):
        JTCLearning(_config(*settings, joints=('x', 'z')), dt, [1.0, 2.0, 3.0], [1.0])
    with pytest.raises(ValueError, match=r'delta_u must be \(2, 400\)'):
        trial_command(['x', 'z'], dt, r, rd, rdd, du[:1])


def test_default_jtc_gains_are_the_lockstep_gains_times_km() -> None:
    pytest.importorskip('rclpy')
    from ilc_controller.pd_controller_params import PARAMETERS as PD
    from ilc_motion_common import jtc_topics
    from slider_sim.sim_params import PARAMETERS as SIM
    d = {s.name: s.default for s in PD + SIM}
    km = d['motor_constant_n_per_a']
    assert jtc_topics.DEFAULT_GAIN_P_N_PER_M == pytest.approx(effort_gain(d['kp_a_per_m'], km),
                                                              rel=1e-12)
    assert jtc_topics.DEFAULT_GAIN_D_NS_PER_M == pytest.approx(effort_gain(d['kd_as_per_m'], km),
                                                               rel=1e-12)


@pytest.mark.parametrize('module', ['slider_sim.jtc_sim_node', 'ilc_controller.jtc_learner_node'])
def test_spec_names_are_unique(module: str) -> None:
    """Each spec name once (their config/<node>.yaml repeats no default: test_one_default)."""
    pytest.importorskip('rclpy')
    import importlib
    spec = importlib.import_module(module).PARAMETERS
    assert len({s.name for s in spec}) == len(spec)


def test_jtc_sim_takes_slider_sims_physics_specs() -> None:
    pytest.importorskip('rclpy')
    from slider_sim import jtc_sim_node, sim_params
    ours = {s.name: s for s in jtc_sim_node.PARAMETERS}
    for s in sim_params.PARAMETERS:
        if s.name in jtc_sim_node.PHYSICS_NAMES:
            # the same spec, settable per joint except the loop's dt_s and substeps
            per_joint = s.name not in jtc_sim_node.SHARED_PHYSICS
            assert ours[s.name] == dataclasses.replace(s, per_joint=per_joint)


def test_jtc_gains_in_the_jtc_layout() -> None:
    pytest.importorskip('rclpy')
    from slider_sim.jtc_sim_node import gain_specs
    specs = {s.name: s.default for s in gain_specs(['x', 'y'])}
    assert specs == {'gains.x.p': 1184.46, 'gains.x.d': 23.37, 'gains.x.ff_velocity_scale': 0.0,
                     'gains.y.p': 1184.46, 'gains.y.d': 23.37, 'gains.y.ff_velocity_scale': 0.0}


def test_jtc_sim_plant_applies_the_trajectory_timed_disturbance_per_joint() -> None:
    """jtc_sim's plant (slider_sim's MultiAxisSimulation): each joint's step force
    acts from its own trajectory-timed window (a SliderSimulation takes its
    disturbance at reset, so setting it afterwards alone would leave it off).
    """
    pytest.importorskip('rclpy')
    from ilc_motion_common.params import spec_defaults
    from slider_sim.jtc_sim_node import PARAMETERS, plant_simulation
    values = {**spec_defaults(PARAMETERS), 'joint_names': ['a', 'b'],
              'disturbance_force_n': 2.0, 'disturbance_start_s': 0.0,
              'coulomb_friction_n': 0.0, 'b.disturbance_force_n': -1.0}
    sim, (da, db) = plant_simulation(values)
    assert sim.joint_names == ('a', 'b')
    assert sim.joints[0].trial_disturbance() is da and sim.joints[1].trial_disturbance() is db
    assert (da.force_n, db.force_n) == (2.0, -1.0)
    for _ in range(10):
        sim.step([0.0, 0.0])
    assert sim.measurement()[1].tolist() == [0.0, 0.0]   # no window yet: no force
    da.window = db.window = (0.0, 1.0)
    for _ in range(10):
        sim.step([0.0, 0.0])
    v = sim.measurement()[1]
    assert v[0] > 0.0 > v[1]                              # pushed by +2 N and -1 N
    _, none = plant_simulation({**values, 'disturbance_force_n': 0.0,
                                'b.disturbance_force_n': 0.0})
    assert none == [None, None]
