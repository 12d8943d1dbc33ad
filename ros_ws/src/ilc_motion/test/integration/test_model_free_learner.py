"""The learner's model-free protocol on the learner alone (the probe plays the
trajectory server and the controller): after a PD / ILC trial it publishes the excitation
input (``law`` ``model_free/excitation``), after the EXCITATION trial the update, both
equal to :class:`ModelFreeILC` driven by hand; the EXCITATION trial is stored with its
phase and is never the best trial; a resumed learner re-arms the excitation from the
stored trial before. Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from test_nodes import DT, LEARNER, STARTUP_S, Probe, spec  # noqa: E402
from test_joint_nodes import needs_joint_reference  # noqa: E402
from test_unfreeze import N, FakeController  # noqa: E402

from ilc_controller.laws import ModelFreeILC, ModelFreeSettings  # noqa: E402
from ilc_controller.trial_store import TrialStore  # noqa: E402
from ilc_motion_common import topics  # noqa: E402
from ilc_motion_common.array_codec import (PHASE_EXCITATION, PHASE_ILC,  # noqa: E402
                                           PHASE_PD, read_feedforward)
from ilc_motion_common.messages import trial_data_message  # noqa: E402

SETTINGS = ModelFreeSettings(step_size=3e4, excitation_a=0.02)


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def _trial(du: np.ndarray, e: np.ndarray) -> dict[str, np.ndarray]:
    u_fb = 100.0 * e
    return {'t': np.arange(N) * DT, 'r': e, 'y': np.zeros(N), 'v': np.zeros(N), 'e': e,
            'u_fb': u_fb, 'u_ff': du, 'u': u_fb + du}


def _run(ctl: FakeController, k: int, e: np.ndarray, phase: int) -> np.ndarray:
    du = ctl.feedforward(k, STARTUP_S)
    ctl.data.publish(trial_data_message(k, _trial(du, e), phase=phase))
    return ctl.feedforward(k + 1)


def _law_field(probe: Probe, k: int) -> str:
    for msg in reversed(probe.msgs[topics.FEEDFORWARD]):
        if read_feedforward(msg).trial == k:
            return read_feedforward(msg).law
    raise AssertionError(f'no Δu tagged {k}')


def test_excitation_then_update_and_resume(launch_node, probe: Probe, tmp_path: Path) -> None:
    ctl = FakeController(probe)
    store = tmp_path / 'store'
    params = dict(storage_dir=str(store), law='model_free',
                  model_free_step_size=SETTINGS.step_size,
                  model_free_excitation_a=SETTINGS.excitation_a)
    learner = launch_node(spec(LEARNER, **params))
    ctl.start()
    t = np.arange(N) * DT
    e0 = 1e-3 * np.sin(2 * np.pi * t / (N * DT))
    hand = ModelFreeILC(SETTINGS, DT)
    du0 = np.zeros(N)
    du1 = _run(ctl, 0, e0, PHASE_PD)       # after the PD trial: its excitation input
    np.testing.assert_allclose(du1, hand.excitation_input(du0, {'e': e0}), rtol=0, atol=1e-15)
    assert not np.allclose(du1, du0)
    assert _law_field(probe, 1) == 'model_free/excitation'
    assert _law_field(probe, 0) == 'model_free'

    # restart: the resumed learner re-arms the excitation of trial 0
    learner.stop()
    probe.msgs[topics.FEEDFORWARD].clear()
    again = launch_node(spec(LEARNER, **params))
    np.testing.assert_array_equal(ctl.feedforward(1, STARTUP_S), du1)
    assert _law_field(probe, 1) == 'model_free/excitation'
    e1 = 0.1 * e0          # the excitation trial's error: smallest, yet never the best
    du2 = _run(ctl, 1, e1, PHASE_EXCITATION)
    hand.set_excitation({'e': e1})
    np.testing.assert_allclose(du2, hand.update(du0, {'e': e0}), rtol=0, atol=1e-15)
    assert not np.allclose(du2, du0)
    assert _law_field(probe, 2) == 'model_free'
    assert 'resumed after trial 0: Δu_1 is its excitation input' in again.log_text()
    status = ctl.status(lambda m: m.next_trial == 2, 'the status after trial 1')
    assert status.best_trial == 0 and status.event == 'learned_excitation_trial_1', status

    e2 = 0.8 * e0          # ILC trial 2 with the updated Δu: its excitation input next
    du3 = _run(ctl, 2, e2, PHASE_ILC)
    np.testing.assert_allclose(du3, hand.excitation_input(du2, {'e': e2}), rtol=0, atol=1e-15)
    assert _law_field(probe, 3) == 'model_free/excitation'
    status = ctl.status(lambda m: m.next_trial == 3, 'the status after trial 2')
    assert status.best_trial == 2, status
    phases = [TrialStore(store).load(k)['phase'] for k in range(3)]
    assert phases == [PHASE_PD, PHASE_EXCITATION, PHASE_ILC]


@needs_joint_reference
def test_two_joints_each_get_their_own_model_free_law(launch_node, ros_node) -> None:
    """Law model_free for two joints (per-joint step sizes): the excitation input and
    the update are each joint's ModelFreeILC driven by hand.
    """
    from test_joint_nodes import JOINTS, reference, reference_msg, two_joint_trial
    from test_nodes import wait_matched
    from ilc_interfaces.msg import Feedforward, TrialData
    from trajectory_msgs.msg import JointTrajectory
    from ilc_motion_common import qos
    n = 300
    probe = Probe(ros_node)
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    ref_pub = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    ref_pub.publish(reference_msg(reference(n)))
    launch_node(spec(LEARNER, law='model_free', joint_names=list(JOINTS),
                     gantry_y={'model_free_step_size': 5e3}))
    du0 = probe.wait_for(lambda: probe.feedforward(0, joint=None), STARTUP_S, 'Δu tagged 0')
    hand = [ModelFreeILC(ModelFreeSettings(), DT),
            ModelFreeILC(ModelFreeSettings(step_size=5e3), DT)]
    trial0 = two_joint_trial(n, seed=1)
    wait_matched(data_pub, 1)
    data_pub.publish(trial_data_message(0, trial0, joint_names=JOINTS))
    du1 = probe.wait_for(lambda: probe.feedforward(1, joint=None), 10.0, 'Δu tagged 1')
    for j, h in enumerate(hand):
        np.testing.assert_allclose(du1[j], h.excitation_input(du0[j], {'e': trial0['e'][j]}),
                                   rtol=0, atol=1e-15)
    trial1 = dict(two_joint_trial(n, seed=2), u_ff=du1)
    data_pub.publish(trial_data_message(1, trial1, phase=PHASE_EXCITATION,
                                        joint_names=JOINTS))
    du2 = probe.wait_for(lambda: probe.feedforward(2, joint=None), 10.0, 'Δu tagged 2')
    for j, h in enumerate(hand):
        h.set_excitation({'e': trial1['e'][j]})
        np.testing.assert_allclose(du2[j], h.update(du0[j], {'e': trial0['e'][j]}),
                                   rtol=0, atol=1e-15)
    assert not np.allclose(du2[0] - du0[0], 0.0) and not np.allclose(du2[1] - du0[1], 0.0)
