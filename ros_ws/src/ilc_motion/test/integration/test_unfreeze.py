"""The way out of a frozen divergence guard (issue 7, fault 6), on the learner alone.

The test's probe plays the trajectory server (publishes the reference) and the
controller (publishes ``ilc/trial_data`` with the Δu the learner published as
``u_ff``). A poisoned trial (a huge error) freezes learning; then either K good
trials at the best Δu or a call of ``~/unfreeze`` (std_srvs/Trigger) unfreezes it.
Every wait is on an event with a deadline, never a fixed sleep.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_interfaces.msg import Feedforward, LearnerStatus, TrialData  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_nodes import DT, LEARNER, STARTUP_S, Probe, spec, wait_matched  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion_common.array_codec import FROZEN, LEARNING  # noqa: E402
from ilc_motion_common.messages import trial_data_message  # noqa: E402
from ilc_motion_common.reference_msg import reference_to_msg  # noqa: E402

N = 50
BEST = 2e-4          # max|e| of the best trial (trial 1) [m]
POISON = 1.0         # max|e| of the poisoned trial [m]: far past 10 × trial-0 max|e|


class FakeController:
    """The probe as trajectory server and controller of a learner started alone."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
        probe.listen(topics.LEARNER_STATUS, LearnerStatus, qos.LATCHED)
        self.ref = probe.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
        self.data = probe.node.create_publisher(TrialData, topics.TRIAL_DATA,
                                                qos.LATCHED)
        self.rng = np.random.default_rng(7)
        self.applied: dict[int, np.ndarray] = {}

    def start(self) -> None:
        wait_matched(self.ref, 1)
        wait_matched(self.data, 1)
        self.ref.publish(reference_to_msg(DT, np.zeros(N), np.zeros(N), np.zeros(N)))

    def feedforward(self, k: int, timeout_s: float = 10.0) -> np.ndarray:
        return self.probe.wait_for(lambda: self.probe.feedforward(k), timeout_s, f'Δu tagged {k}')

    def learning_state(self, k: int) -> int:
        """``learning_state`` (LEARNING / FROZEN) of the (last) Δu for trial k."""
        self.feedforward(k)
        for msg in reversed(self.probe.msgs[topics.FEEDFORWARD]):
            if msg.trial == k:
                return msg.learning_state
        raise AssertionError(f'no Δu tagged {k}')

    def run_trial(self, k: int, peak_m: float) -> np.ndarray:
        """Trial k with the published Δu_k and max|e| = peak_m; returns Δu_{k+1}."""
        du_k = self.applied[k] = self.feedforward(k, STARTUP_S if k == 0 else 10.0)
        e = np.full(N, peak_m)
        u_fb = self.rng.standard_normal(N)
        trial = {'t': np.arange(N) * DT, 'r': e, 'y': np.zeros(N), 'v': np.zeros(N), 'e': e,
                 'u_fb': u_fb, 'u_ff': du_k, 'u': u_fb + du_k}
        self.data.publish(trial_data_message(k, trial))
        return self.feedforward(k + 1)

    def status(self, match, what: str) -> LearnerStatus:
        """The last learner status for which ``match(status)`` holds (waits for one)."""
        return self.probe.wait_for(
            lambda: [m for m in self.probe.msgs[topics.LEARNER_STATUS] if match(m)],
            10.0, what)[-1]

    def poison(self) -> None:
        """Trials 0 and 1 converge (best: trial 1), trial 2 is poisoned: frozen."""
        self.run_trial(0, 1e-3)
        self.run_trial(1, BEST)
        du_3 = self.run_trial(2, POISON)
        np.testing.assert_array_equal(du_3, self.applied[1])
        assert self.learning_state(3) == FROZEN
        self.status(lambda m: m.event == 'diverged_at_trial_2', 'the frozen status')


@pytest.fixture
def ctl(probe: Probe) -> FakeController:
    return FakeController(probe)


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def call_unfreeze(probe: Probe) -> Trigger.Response:
    client = probe.node.create_client(Trigger, '/ilc_learner/unfreeze')
    assert client.wait_for_service(timeout_sec=STARTUP_S), 'no /ilc_learner/unfreeze service'
    future = client.call_async(Trigger.Request())
    wait_until(future.done, 10.0, what='the answer of /ilc_learner/unfreeze')
    return future.result()


def test_k_good_trials_at_the_best_delta_u_unfreeze_learning(launch_node, ctl) -> None:
    learner = launch_node(spec(LEARNER))     # default divergence_unfreeze_after_trials: 3
    ctl.start()
    ctl.poison()
    best = ctl.applied[1]
    # Two good trials at the best Δu: still frozen, Δu stays the best.
    for k in (3, 4):
        np.testing.assert_array_equal(ctl.run_trial(k, BEST), best)
        assert ctl.learning_state(k + 1) == FROZEN
    # The third unfreezes; Δu_6 is learned from trial 5, from the best Δu.
    du_6 = ctl.run_trial(5, BEST)
    status = ctl.status(lambda m: m.event == 'unfrozen_after_trial_5', 'the unfrozen status')
    assert (status.learning_state, status.best_trial) == (LEARNING, 1), status
    assert not np.array_equal(du_6, best)
    assert ctl.learning_state(6) == LEARNING
    wait_until(lambda: 'learning UNFROZEN after trial 5: 3 good trials' in learner.log_text(),
               10.0, what='the unfreeze log line')
    # Learning goes on.
    du_7 = ctl.run_trial(6, BEST / 2)
    assert not np.array_equal(du_7, du_6)
    ctl.status(lambda m: m.event == 'learned_trial_6', 'learning after the unfreeze')
    assert learner.is_running()


def test_a_request_unfreezes_learning_and_is_replayed_on_resume(
        launch_node, ctl, probe: Probe, tmp_path: Path) -> None:
    store = tmp_path / 'store'
    params = dict(storage_dir=str(store))
    learner = launch_node(spec(LEARNER, **params))
    ctl.start()
    ctl.run_trial(0, 1e-3)
    refused = call_unfreeze(probe)               # not frozen: refused with a reason
    assert not refused.success and 'not frozen' in refused.message, refused.message
    ctl.run_trial(1, BEST)
    ctl.run_trial(2, POISON)
    ctl.learning_state(3)
    ctl.status(lambda m: m.learning_state == FROZEN, 'the frozen status')
    answer = call_unfreeze(probe)
    assert answer.success and 'unfrozen before trial 3' in answer.message, answer.message
    status = ctl.status(lambda m: m.event == 'unfrozen_by_request',
                        'the unfrozen-by-request status')
    assert status.learning_state == LEARNING, status
    assert json.loads((store / 'unfreeze_requests.json').read_text()) == {'before_trial': [3]}
    wait_until(lambda: 'learning UNFROZEN by request' in learner.log_text(), 10.0,
               what='the request log line')
    # Trial 3 ran with the best Δu; learning resumes from it.
    np.testing.assert_array_equal(ctl.feedforward(3), ctl.applied[1])
    du_4 = ctl.run_trial(3, BEST)
    assert not np.array_equal(du_4, ctl.applied[1]) and ctl.learning_state(4) == LEARNING
    ctl.status(lambda m: m.event == 'learned_trial_3', 'learning after the request')
    # A restarted learner replays the recorded request: it resumes learning, not frozen.
    learner.stop()
    probe.msgs[topics.FEEDFORWARD].clear()
    probe.msgs[topics.LEARNER_STATUS].clear()
    again = launch_node(spec(LEARNER, **params))
    np.testing.assert_array_equal(ctl.feedforward(4, STARTUP_S), du_4)
    assert ctl.learning_state(4) == LEARNING
    status = ctl.status(lambda m: m.next_trial == 4, 'the resumed status')
    assert status.learning_state == LEARNING, status
    assert 'learning FROZEN' not in again.log_text()
