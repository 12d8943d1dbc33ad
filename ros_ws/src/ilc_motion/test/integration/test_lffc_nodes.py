"""LFFC mode of pd_controller and the learner started from the LFFC, on live topics.

slider_sim, trajectory_server, pd_controller and ilc_learner in the test's own ROS
domain; the test node only starts the trials, each with the phase of the experiment
plan for ``lffc_trials: 1`` (:func:`ilc_motion.orchestrator.trial_phase`). Trial 0 is
PD only, trial 1 LFFC + PD (the learner's Δu_1 arrives and is ignored), trial 2 PD + Δu_2 with
Δu_2 = Q(u_lffc,1 + L·u_fb,1). Expected values come from the pure maths modules
(``ilc_controller.closed_loop.simulate_closed_loop``, the same TrialController as the
node, ``pd_type_update``).
Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,  # noqa: E402
                       ReliabilityPolicy)
from ilc_interfaces.msg import Feedforward, LffcParameters, TrialData, TrialStart  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion.experiment import trial_phase  # noqa: E402
from ilc_motion_common.array_codec import (PHASE_ILC, PHASE_LFFC, PHASE_PD,  # noqa: E402
                                           TRIAL_SIGNALS, lffc_parameter_values)
from ilc_controller.trial_record import LFFC_SIGNALS  # noqa: E402

from test_nodes import (DT, LEARNER, PD, SIM, STARTUP_S, TRAJ, Probe,  # noqa: E402
                        default_simulation, spec, wait_matched)

# A deeper reader queue than the publisher's depth 1: no message may be overwritten
# in the probe before its callback runs (compatible with a depth-1 latched writer).
LFFC_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def trial_msg(probe: Probe, k: int):
    """The (last) TrialData message of trial k."""
    for msg in reversed(probe.msgs[topics.TRIAL_DATA]):
        if msg.trial == k:
            return msg
    return None


def lffc_messages(probe: Probe, k: int) -> list[tuple[int, np.ndarray]]:
    """(sample m, (a_m, b_m, c_m, d_m)) of the lffc/parameters of trial k."""
    return [(msg.sample, lffc_parameter_values(msg)[0])
            for msg in probe.msgs[topics.LFFC_PARAMETERS] if msg.trial == k]


def test_lffc_trial_matches_simulation_and_initialises_the_ilc(launch_node, probe: Probe) -> None:
    from ilc_controller.ilc import ILCSettings, pd_type_update
    from ilc_controller.lffc import LFFCSettings, MRASFeedforward
    from ilc_controller.pd import PDController
    from ilc_controller.closed_loop import simulate_closed_loop
    from trajectory_server.profiles import printer_profile

    n, every = 1000, 100
    gains = dict(gain_acceleration=30.0, gain_velocity=20.0, gain_coulomb=30.0, gain_bias=15.0)
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    probe.listen(topics.LFFC_PARAMETERS, LffcParameters, LFFC_READER)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    sim_params = dict(disturbance_start_s=0.5, noise_std_m=1e-6, noise_seed=3)
    launch_node(spec(TRAJ, duration_s=n * DT))
    launch_node(spec(SIM, **sim_params))
    pd = launch_node(spec(PD, lffc_publish_every=every,
                          **{f'lffc_{key}': value for key, value in gains.items()}))
    learner = launch_node(spec(LEARNER))
    wait_matched(start, 2)

    def run(k: int) -> dict[str, np.ndarray]:
        probe.wait_for(lambda: probe.feedforward(k), STARTUP_S, f'Δu tagged {k}')
        start.publish(trial_start_msg(k, 0, phase=trial_phase(k, lffc_trials=1)))
        return probe.wait_for(lambda: probe.trial(k), 30.0, f'trial data {k}')

    trials = [run(k) for k in range(3)]
    du = [probe.feedforward(k) for k in range(3)]
    probe.wait_for(lambda: probe.feedforward(3), 10.0, 'Δu tagged 3')

    ref = printer_profile(dt=DT, duration_s=n * DT)
    pd_law = PDController(207.8, 4.10)
    sim = default_simulation(**sim_params)
    lffc = MRASFeedforward(LFFCSettings(**gains))
    # Trial 1 gets the Δu_1 the node was sent: both the node and the numpy loop run
    # the TrialController, which does not apply it in an LFFC trial (u = u_fb + u_lffc).
    expected = [simulate_closed_loop(sim, ref, pd_law, np.zeros(n), trial=0),
                simulate_closed_loop(sim, ref, pd_law, du[1], trial=1, lffc=lffc),
                None]
    final_parameters = lffc.parameters
    ilc = ILCSettings()

    # Trial 0: PD only, standard signals, phase PD echoed.
    assert list(trials[0]) == list(TRIAL_SIGNALS)
    assert trial_msg(probe, 0).phase == PHASE_PD
    np.testing.assert_array_equal(du[0], np.zeros(n))
    for name in TRIAL_SIGNALS:
        np.testing.assert_allclose(trials[0][name], expected[0][name], rtol=0, atol=1e-9,
                                   err_msg=f'trial 0 {name}')
    np.testing.assert_allclose(du[1], pd_type_update(du[0], trials[0]['u_fb'], DT, ilc),
                               rtol=0, atol=1e-12)
    assert np.max(np.abs(du[1])) > 0.01  # a real Δu_1, which trial 1 must ignore

    # Trial 1: LFFC + PD; Δu_1 ignored; u_ff = u_lffc; the parameter trajectories.
    t1, e1 = trials[1], expected[1]
    assert list(t1) == list(TRIAL_SIGNALS) + list(LFFC_SIGNALS)
    msg1 = trial_msg(probe, 1)
    assert msg1.phase == PHASE_LFFC and msg1.health.valid, msg1.health
    assert {s.name: s.unit for s in msg1.signals}['lffc_a_m'] == 'A*s^2/m'
    for name in TRIAL_SIGNALS + LFFC_SIGNALS:
        np.testing.assert_allclose(t1[name], e1[name], rtol=0, atol=1e-9,
                                   err_msg=f'trial 1 {name}')
    np.testing.assert_array_equal(t1['u_ff'], t1['u_lffc'])
    np.testing.assert_allclose(t1['u'], t1['u_fb'] + t1['u_lffc'], rtol=0, atol=1e-12)
    assert np.max(np.abs(t1['u_lffc'])) > 0.05 and np.ptp(t1['lffc_a_m']) > 0.0
    assert 'the LFFC feed-forward replaces Δu_1 in this trial' in pd.log_text()

    # lffc/parameters: every `every` samples and at the end, with the final parameters.
    msgs = probe.wait_for(lambda: (lambda m: m if m and m[-1][0] == n else None)(
        lffc_messages(probe, 1)), 10.0, 'the final lffc/parameters of trial 1')
    assert [m[0] for m in msgs] == list(range(every, n + 1, every))
    np.testing.assert_allclose(msgs[-1][1], final_parameters, rtol=0, atol=1e-12)
    for m, values in msgs[:-1]:  # the parameters sample m uses
        np.testing.assert_allclose(values, [e1[f'lffc_{p}'][m] for p in ('a_m', 'b_m', 'c_m',
                                                                         'd_m')],
                                   rtol=0, atol=1e-12, err_msg=f'sample {m}')
    assert not lffc_messages(probe, 0) and not lffc_messages(probe, 2)

    # The learner starts the ILC from the LFFC feed-forward: Δu_2 = Q(u_lffc,1 + L u_fb,1).
    np.testing.assert_allclose(du[2], pd_type_update(t1['u_lffc'], t1['u_fb'], DT, ilc),
                               rtol=0, atol=1e-12)
    wait_until(lambda: 'ILC initialised from the LFFC feed-forward of trial 1'
               in learner.log_text(), 10.0, what='the learner to log its LFFC start')
    assert 'differs from the Δu' not in learner.log_text()

    # Trial 2: PD + Δu_2 only (the LFFC parameters stay, but the LFFC is off).
    expected[2] = simulate_closed_loop(sim, ref, pd_law, du[2], trial=2)
    assert list(trials[2]) == list(TRIAL_SIGNALS)
    assert trial_msg(probe, 2).phase == PHASE_ILC
    for name in TRIAL_SIGNALS:
        np.testing.assert_allclose(trials[2][name], expected[2][name], rtol=0, atol=1e-9,
                                   err_msg=f'trial 2 {name}')
    np.testing.assert_allclose(probe.feedforward(3),
                               pd_type_update(du[2], trials[2]['u_fb'], DT, ilc),
                               rtol=0, atol=1e-12)
    peaks = [float(np.max(np.abs(t['e']))) for t in trials]
    print('max|e| PD, LFFC + PD, ILC from LFFC: ' + ', '.join(f'{p:.3e}' for p in peaks))
    assert peaks[1] < peaks[0]


def test_learner_learns_from_the_applied_feedforward(launch_node, probe: Probe) -> None:
    """Base of the update = the trial's u_ff; a difference from the published Δu_k is
    warned in an ILC trial and expected (info) in an LFFC trial (phase LFFC).
    """
    from ilc_controller.ilc import ILCSettings, pd_type_update
    from ilc_motion_common.messages import trial_data_message
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    n = 500
    launch_node(spec(TRAJ, duration_s=n * DT))
    # random signals give a Δu above 10 A: no drive limit (the law's output is compared)
    learner = launch_node(spec(LEARNER, current_limit_a=0.0))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    wait_matched(data_pub, 1)
    rng = np.random.default_rng(5)

    def trial(u_ff: np.ndarray) -> dict[str, np.ndarray]:
        r = np.sin(np.arange(n) * DT * 4.0)
        y = r - 1e-3 * rng.standard_normal(n)
        u_fb = rng.standard_normal(n)
        return {'t': np.arange(n) * DT, 'r': r, 'y': y, 'v': np.zeros(n), 'e': r - y,
                'u_fb': u_fb, 'u_ff': u_ff, 'u': u_fb + u_ff}

    # Trial 0 applied something else than the published Δu_0 = 0: warned, learned from it.
    t0 = trial(np.full(n, 0.1))
    data_pub.publish(trial_data_message(0, t0))
    du1 = probe.wait_for(lambda: probe.feedforward(1), 10.0, 'Δu tagged 1')
    np.testing.assert_allclose(du1, pd_type_update(t0['u_ff'], t0['u_fb'], DT, ILCSettings()),
                               rtol=0, atol=1e-12)
    wait_until(lambda: 'the u_ff the controller applied differs from the Δu_0'
               in learner.log_text(), 10.0, what='the mismatch warning')
    # Trial 1 is an LFFC trial: its u_ff (u_lffc) is the base, without a warning.
    u_lffc = 0.2 * np.cos(np.arange(n) * DT * 7.0)
    t1 = trial(u_lffc)
    t1['u_lffc'] = u_lffc
    data_pub.publish(trial_data_message(1, t1, phase=PHASE_LFFC))
    du2 = probe.wait_for(lambda: probe.feedforward(2), 10.0, 'Δu tagged 2')
    np.testing.assert_allclose(du2, pd_type_update(u_lffc, t1['u_fb'], DT, ILCSettings()),
                               rtol=0, atol=1e-12)
    log = learner.log_text()
    assert 'ILC initialised from the LFFC feed-forward of trial 1' in log
    assert 'differs from the Δu_1' not in log
