"""TrialController: the per-sample trial logic pd_controller and the numpy loop share."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ilc_controller.closed_loop import run_trial, simulate_closed_loop
from ilc_controller.lffc import LFFCSettings, MRASFeedforward
from ilc_controller.pd import PDController
from ilc_controller.trial_controller import TrialController
from ilc_controller.trial_record import LFFC_SIGNALS, Phase
from ilc_motion_common.array_codec import TRIAL_SIGNALS, Health
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from trajectory_server.profiles import printer_profile

DT = 1e-3
DT_NS = 1_000_000
PD = PDController(207.8, 4.10)


def _ref(n: int = 6):
    return printer_profile(dt=DT, duration_s=n * DT)


def _armed(n: int = 6, du=None, phase=Phase.ILC, lffc=None) -> TrialController:
    tc = TrialController(PD, lffc, current_limit_a=10.0)
    tc.arm(3, _ref(n), np.full(n, 0.01) if du is None else du, phase)
    return tc


def test_phase_values_are_the_messages():
    """The phases are TrialData's PHASE_* values (what trial/start carries)."""
    from ilc_interfaces.msg import TrialData
    assert (Phase.PD, Phase.LFFC, Phase.ILC) == (TrialData.PHASE_PD, TrialData.PHASE_LFFC,
                                                 TrialData.PHASE_ILC)


def test_answer_is_pd_plus_delta_u_and_the_record_holds_the_trial():
    n = 4
    ref = _ref(n)
    du = np.array([0.1, -0.2, 0.3, 0.0])
    tc = _armed(n, du)
    ys = [0.0, 1e-4, -2e-4, 3e-4]
    for k, y in enumerate(ys):
        u = tc.receive(k * DT_NS, [y], [0.01 * k])
        assert u == PD.command(ref.position[k] - y, ref.velocity[k] - 0.01 * k) + du[k]
    assert not tc.active and tc.next_sample == n and tc.faults == []
    rec = tc.record()
    assert rec.trial == 3 and rec.phase is Phase.ILC and rec.valid and rec.health.clean
    assert tuple(rec.signals) == TRIAL_SIGNALS and rec.joint_names == ('slider',)
    assert rec.signals['t'].shape == (n,) and rec.signals['y'].shape == (1, n)
    s = rec.joint_signals(0)
    np.testing.assert_array_equal(s['y'], ys)
    np.testing.assert_array_equal(s['u_ff'], du)
    np.testing.assert_array_equal(s['u'], s['u_fb'] + du)
    np.testing.assert_array_equal(s['e'], ref.position - np.array(ys))


def test_duplicate_conflict_stale_lost_and_bad_follow_the_lockstep_rules():
    tc = _armed(8)
    u0 = tc.receive(0, [0.0], [0.0])
    assert tc.receive(0, [0.0], [0.0]) == u0        # state 0 resent: same command
    assert tc.counters.dup == 1 and tc.faults == []  # the start-up handshake: not logged
    u1 = tc.receive(DT_NS, [1e-5], [0.0])
    assert tc.receive(DT_NS, [1e-5], [0.0]) == u1
    assert [f.kind for f in tc.faults] == ['duplicate']
    tc.faults.clear()
    assert tc.receive(DT_NS, [2e-5], [0.0]) is None   # a different state 1: a conflict
    assert tc.counters.bad == 1 and tc.counters.conflicts == 1 and not tc.counters.valid
    assert tc.receive(0, [0.0], [0.0]) is None        # older than the last one: stale
    assert tc.receive(99 * DT_NS, [0.0], [0.0]) is None   # past the end: stale
    assert tc.counters.stale == 2
    assert tc.receive(2 * DT_NS + 1, [0.0], [0.0]) is None  # off the n·dt grid
    assert tc.receive(2 * DT_NS, [], [0.0]) is None          # no position
    assert tc.receive(2 * DT_NS, [math.nan], [0.0]) is None  # non-finite
    assert tc.counters.bad == 4 and tc.next_sample == 2
    assert [f.kind for f in tc.faults] == ['conflict', 'stale', 'stale', 'bad', 'bad', 'bad']
    tc.faults.clear()
    assert tc.receive(5 * DT_NS, [1e-5], [0.0]) is not None   # states 2..4 lost
    assert tc.counters.lost == 3 and tc.next_sample == 6
    assert [f.kind for f in tc.faults] == ['lost']
    assert tc.receive(5 * DT_NS, [1e-5, 0.0], [0.0, 0.0]) is None  # two values: bad
    assert tc.counters.bad == 5
    tc.faults.clear()
    rec = tc.record()
    assert np.all(np.isnan(rec.signals['y'][0, 2:5])) and rec.signals['y'][0, 5] == 1e-5
    assert not rec.valid
    assert rec.health.health() == Health(valid=False, lost=3, dup=2, stale=2, bad=5)


def test_answer_without_a_stamp_is_receive_of_state_n():
    a, b = _armed(3), _armed(3)
    for n, y in enumerate((0.0, 2e-5, -1e-5)):
        assert a.answer(n, y, 0.1) == b.receive(n * DT_NS, (y,), (0.1,))
    with pytest.raises(ValueError, match='not the expected one'):
        a.answer(0, 0.0, 0.0)
    assert not a.active


def test_a_flood_of_one_bad_state_is_throttled():
    tc = _armed(4)
    for _ in range(3):
        tc.receive(DT_NS + 5, [0.0], [0.0])
    assert [f.throttle for f in tc.faults] == [False, True, True]


def test_feedforward_is_checked_not_clipped():
    tc = TrialController(PD, current_limit_a=1.0)
    assert tc.check_feedforward(np.array([0.5, -0.9]), 2) == 0.9
    for values, n, message in ((np.ones(3), 2, '3 values, the reference has 2'),
                               (np.array([0.0, math.inf]), 2, 'non-finite'),
                               (np.array([0.0, -1.5]), None, 'exceeds the current limit 1 A')):
        with pytest.raises(ValueError, match=message):
            tc.check_feedforward(values, n)
    with pytest.raises(ValueError, match='current limit'):
        tc.arm(1, _ref(2), np.array([0.0, 2.0]), Phase.ILC)
    with pytest.raises(ValueError, match='delta_u must have 2 values'):
        tc.arm(1, _ref(2), np.zeros(3), Phase.ILC)
    with pytest.raises(ValueError, match='no LFFC'):
        tc.arm(1, _ref(2), None, Phase.LFFC)
    with pytest.raises(ValueError, match='current_limit_a'):
        TrialController(PD, current_limit_a=0.0)


def test_lffc_trial_records_the_parameters_and_carries_them_over():
    ref = printer_profile(dt=DT, duration_s=1.0)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT, disturbance=Disturbance(2.0, 0.5))
    lffc = MRASFeedforward(LFFCSettings(30.0, 30.0, 30.0, 30.0))
    tc = TrialController(PD, lffc)
    first = run_trial(sim, tc, ref, np.full(ref.n, 0.2), trial=1, phase=Phase.LFFC)
    assert tuple(first.signals) == TRIAL_SIGNALS + LFFC_SIGNALS and first.phase is Phase.LFFC
    s = first.joint_signals(0)
    np.testing.assert_array_equal(s['u_ff'], s['u_lffc'])
    np.testing.assert_array_equal(s['u'], s['u_fb'] + s['u_lffc'])
    assert s['lffc_a_m'][0] == 0.0
    after_first = lffc.parameters
    second = run_trial(sim, tc, ref, None, trial=2, phase=Phase.LFFC)
    assert [second.signals[f'lffc_{p}'][0, 0] for p in ('a_m', 'b_m', 'c_m', 'd_m')] == \
        pytest.approx(after_first, rel=1e-15, abs=0.0)
    # an ILC trial after it applies Δu and leaves the LFFC parameters alone
    after_second = lffc.parameters
    assert after_second != after_first
    du = s['u_lffc']
    ilc = run_trial(sim, tc, ref, du, trial=3, phase=Phase.ILC)
    assert tuple(ilc.signals) == TRIAL_SIGNALS
    np.testing.assert_array_equal(ilc.signals['u_ff'][0], du)
    assert lffc.parameters == after_second


def test_records_of_successive_trials_do_not_share_buffers():
    ref = printer_profile(dt=DT, duration_s=0.5)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT)
    a = simulate_closed_loop(sim, ref, PD, None, trial=0)
    y0 = a['y'].copy()
    simulate_closed_loop(sim, ref, PD, np.full(ref.n, 0.3), trial=1)
    np.testing.assert_array_equal(a['y'], y0)


def test_closed_loop_stops_on_a_state_it_cannot_answer():
    class Broken:
        dt = DT

        def reset(self, trial):
            pass

        def measurement(self):
            return math.nan, 0.0

        def step(self, u):
            raise AssertionError('never stepped')

    with pytest.raises(ValueError, match='bad state .*non-finite position nan'):
        simulate_closed_loop(Broken(), _ref(3), PD)


# -- several joints --------------------------------------------------------------------

PD_Y = PDController(150.0, 2.5)        # the second joint's gains differ from the first's
JOINTS = ('gx', 'gy')


def _ref2(n: int):
    """Two joints: the printer profile on gx, a scaled, shifted copy on gy."""
    one = printer_profile(dt=DT, duration_s=n * DT, stroke_m=0.1)
    two = printer_profile(dt=DT, duration_s=n * DT, stroke_m=0.05, dwell_s=0.3)
    return SimpleNamespace(dt=DT, joint_names=JOINTS,
                           position=np.vstack([one.position, two.position]),
                           velocity=np.vstack([one.velocity, two.velocity]),
                           acceleration=np.vstack([one.acceleration, two.acceleration]))


class TwoAxes:
    """Two independent SliderSimulations behind the n-joint simulator interface."""

    def __init__(self, a: SliderSimulation, b: SliderSimulation) -> None:
        self.axes = (a, b)
        self.dt = a.dt

    def reset(self, trial: int) -> None:
        for s in self.axes:
            s.reset(trial)

    def measurement(self):
        m = [s.measurement() for s in self.axes]
        return np.array([p for p, _ in m]), np.array([v for _, v in m])

    def step(self, currents) -> None:
        assert len(currents) == 2
        for s, i in zip(self.axes, currents):
            s.step(float(i))


def _axes():
    heavy = LinearFrictionPlant.rigid(RigidParams(mass_kg=0.6))
    return (SliderSimulation(LinearFrictionPlant.rigid(), DT, disturbance=Disturbance(2.0, 0.3)),
            SliderSimulation(heavy, DT, noise_std_m=1e-6, noise_seed=4))


def test_two_joints_each_get_their_own_pd_and_feedforward():
    """Hand computation: u_j = Kp_j·(r_j − y_j) + Kd_j·(ṙ_j − v_j) + Δu_j[n]."""
    n = 3
    ref = _ref2(n)
    du = np.array([[0.1, -0.2, 0.3], [0.01, 0.02, -0.03]])
    tc = TrialController([PD, PD_Y], current_limit_a=10.0, joint_names=JOINTS)
    tc.arm(2, ref, du, Phase.ILC)
    ys = [(1e-4, -2e-4), (3e-4, 5e-5), (-1e-4, 2e-4)]
    vs = [(0.01, -0.02), (0.0, 0.03), (0.05, 0.0)]
    for k in range(n):
        u = tc.receive(k * DT_NS, ys[k], vs[k])
        expected = [kp * (ref.position[j, k] - ys[k][j]) + kd * (ref.velocity[j, k] - vs[k][j])
                    + du[j, k] for j, (kp, kd) in enumerate(((207.8, 4.10), (150.0, 2.5)))]
        assert isinstance(u, np.ndarray) and u.shape == (2,)
        np.testing.assert_allclose(u, expected, rtol=1e-15, atol=1e-15)
    rec = tc.record()
    assert rec.joint_names == JOINTS and rec.signals['t'].shape == (n,)
    assert all(rec.signals[name].shape == (2, n) for name in TRIAL_SIGNALS[1:])
    np.testing.assert_array_equal(rec.signals['y'], np.array(ys).T)
    np.testing.assert_array_equal(rec.signals['u_ff'], du)
    np.testing.assert_array_equal(rec.signals['e'], ref.position - np.array(ys).T)


def test_two_joints_faults_and_refusals():
    ref = _ref2(4)
    tc = TrialController([PD, PD_Y], current_limit_a=1.0, joint_names=JOINTS)
    with pytest.raises(ValueError, match=r'joint gy: max \|Δu\| 1.500e\+00 A exceeds'):
        tc.arm(0, ref, np.array([[0.0] * 4, [0.0, 1.5, 0.0, 0.0]]), Phase.ILC)
    with pytest.raises(ValueError, match=r'delta_u must have 4 values for each of 2 joints'):
        tc.arm(0, ref, np.zeros(4), Phase.ILC)
    wrong = SimpleNamespace(**{**vars(ref), 'joint_names': ('gy', 'gx')})
    with pytest.raises(ValueError, match=r"reference is for joints \['gy', 'gx'\], the "
                                         r"controller for \['gx', 'gy'\]"):
        tc.arm(0, wrong, None, Phase.ILC)
    with pytest.raises(ValueError, match='no LFFC'):
        tc.arm(0, ref, None, Phase.LFFC)
    with pytest.raises(ValueError, match='2 PD laws: give the joint_names'):
        TrialController([PD, PD_Y])
    with pytest.raises(ValueError, match='1 LFFCs for 2 joints'):
        TrialController([PD, PD_Y], [MRASFeedforward()], joint_names=JOINTS)
    tc.arm(0, ref, None, Phase.ILC)
    u0 = tc.receive(0, [0.0, 0.0], [0.0, 0.0])
    assert tc.receive(0, [0.0, 0.0], [0.0, 0.0]).tolist() == u0.tolist()   # resend
    assert tc.receive(DT_NS, [0.0], [0.0]) is None                         # one value
    assert tc.receive(DT_NS, [0.0, math.nan], [0.0, 0.0]) is None         # non-finite
    assert tc.receive(0, [0.0, 1e-3], [0.0, 0.0]) is None                  # a conflict
    assert tc.counters.bad == 3 and tc.counters.conflicts == 1 and tc.counters.dup == 1
    assert tc.receive(3 * DT_NS, [1e-5, 2e-5], [0.0, 0.0]).shape == (2,)  # 1, 2 lost
    rec = tc.record()
    assert rec.health.lost == 2 and np.all(np.isnan(rec.signals['u'][:, 1:3]))
    assert rec.signals['y'][:, 3].tolist() == [1e-5, 2e-5]


def test_two_uncoupled_joints_are_two_one_joint_closed_loops():
    """The same trials, joint by joint: PD, ILC and LFFC (its parameters carrying over)."""
    n = 1500
    ref = _ref2(n)
    du = np.vstack([0.05 * np.sin(np.arange(n) * 0.01), -0.03 * np.cos(np.arange(n) * 0.02)])
    pds = [PD, PD_Y]
    lffcs = [MRASFeedforward(LFFCSettings(30.0, 30.0, 30.0, 30.0)), MRASFeedforward()]
    alone = [MRASFeedforward(LFFCSettings(30.0, 30.0, 30.0, 30.0)), MRASFeedforward()]
    two, ones = TwoAxes(*_axes()), _axes()
    for k, (delta_u, phase) in enumerate(((None, Phase.PD), (du, Phase.ILC),
                                          (None, Phase.LFFC), (None, Phase.LFFC))):
        lf = lffcs if phase is Phase.LFFC else None
        both = simulate_closed_loop(two, ref, pds, delta_u, trial=k, lffc=lf, phase=phase,
                                    joint_names=JOINTS)
        assert both['t'].shape == (n,) and both['y'].shape == (2, n)
        for j in range(2):
            ref_j = SimpleNamespace(dt=DT, position=ref.position[j], velocity=ref.velocity[j],
                                    acceleration=ref.acceleration[j])
            one = simulate_closed_loop(ones[j], ref_j, pds[j],
                                       None if delta_u is None else delta_u[j], trial=k,
                                       lffc=alone[j] if lf else None, phase=phase)
            assert set(one) == set(both)
            for name, values in one.items():
                got = both[name] if name == 't' else both[name][j]
                np.testing.assert_allclose(got, values, rtol=0.0, atol=1e-12, err_msg=name)
    assert np.max(np.abs(both['e'])) < 1e-2


def test_a_rerun_of_an_lffc_trial_starts_from_its_start_parameters():
    """LFFC trial 1 aborted half-way and armed again repeats trial 1 bit for bit (an
    early main started the rerun from the aborted attempt's adapted parameters: the
    issue's rerun of trial 1 at 9.93e-4 m instead of 2.476e-3 m); trial 2 then starts
    from trial 1's end, as without the abort.
    """
    ref = printer_profile(dt=DT, duration_s=0.5)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT, disturbance=Disturbance(2.0, 0.3))

    def lffc_runs(abort_at: int | None) -> list:
        lffc = MRASFeedforward(LFFCSettings(30.0, 30.0, 30.0, 30.0))
        tc = TrialController(PD, lffc)
        if abort_at is not None:
            sim.reset(1)
            tc.arm(1, ref, None, Phase.LFFC)
            for n in range(abort_at):
                y, v = sim.measurement()
                u = tc.receive_one(n * DT_NS, (y,), (v,))
                assert u is not None
                sim.step(u)
            tc.abandon()
            assert lffc.parameters != LFFCSettings(30.0, 30.0, 30.0, 30.0).initial_parameters
        return [run_trial(sim, tc, ref, None, trial=k, phase=Phase.LFFC) for k in (1, 2)]

    clean, rerun = lffc_runs(None), lffc_runs(3 * ref.n // 4)
    for a, b in zip(clean, rerun):
        for name in a.signals:
            np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
