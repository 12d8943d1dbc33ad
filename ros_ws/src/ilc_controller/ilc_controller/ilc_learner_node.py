"""ilc_learner: learns Δu_{k+1} from trial k and publishes it (latched).

A thin adapter over :class:`ilc_controller.learner.Learner` (the rules: which trial is
learned, refused, stored; the divergence guard; resume; model_free's EXCITATION
trials) with its parameters declared in :mod:`ilc_controller.learner_params`.

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``reference`` (latched JointTrajectory): N and dt.
- sub ``ilc/trial_data`` (latched ilc_interfaces/TrialData): the whole trial k;
  ``health.valid`` false (lockstep states lost) refuses it.
- sub ``slider/command_timing`` (latched ilc_interfaces/CommandTiming): a wall-clock
  trial whose late + missing commands exceed ``max_command_miss_fraction`` of N is
  refused (event ``rejected_timing_trial_<k>``); trial data of a trial announced as
  wall-clock waits for that trial's final timing.
- pub ``ilc/feedforward`` (latched ilc_interfaces/Feedforward): Δu_k [A] for trial k
  (``law`` ``<law>/excitation`` for a model_free excitation input).
- pub ``ilc/learner_status`` (latched ilc_interfaces/LearnerStatus).
- service ``~/unfreeze`` (std_srvs/Trigger): unfreeze a frozen divergence guard.

Several joints (``joint_names``): one law per joint, or a MIMO law once over all
(``joint_laws.joint_laws``; a model-based law on the coupled model file ``model_file``);
Δu is (n_joints, N). Faults: docs/ERRORS.md.
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from ilc_interfaces.msg import CommandTiming, Feedforward, LearnerStatus, TrialData
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.laws import default_model
from ilc_controller.learner import Learner, Outcome, TrialInput, learner_config
from ilc_controller.learner_params import PARAMETERS, WIRED_LAWS  # noqa: F401 (re-exported)
from ilc_controller.trial_store import TrialStore
from ilc_motion_common.log_levels import log_at
from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import (EXCITATION_LAW_SUFFIX, PHASE_EXCITATION, CodecError,
                                           Feedforward as FeedforwardData,
                                           command_timing_authentic, feedforward_msg,
                                           read_trial_data, trial_data_authentic)
from ilc_motion_common.command_timing import (CommandTiming as Timing, timing_from_msg,
                                              timing_refusal)
from ilc_motion_common.executors import run_node
from ilc_motion_common.frame_gate import BARE_TAG, TRIAL_TAGGED
from ilc_motion_common.graph_guard import (KEY_PARAM_SPEC, RefusalLog, gated_subscription,
                                           load_node_key, received_reference)
from ilc_motion_common.messages import RCLPY
from ilc_motion_common.params import ParameterError, declare_parameters

#: Latched status topic of the learner (ilc_interfaces/LearnerStatus).
LEARNER_STATUS = topics.LEARNER_STATUS
#: Service (std_srvs/Trigger) that unfreezes a frozen divergence guard.
UNFREEZE_SERVICE = '~/unfreeze'


def slider_default_model(law: str, dt: float) -> Any:
    """The design model without a model file: the Table-1 rigid plant under the
    pd_controller's default PD gains.
    """
    from ilc_controller.pd_controller_params import PARAMETERS as PD
    from ilc_model.slider import LinearFrictionPlant
    pd = {spec.name: spec.default for spec in PD}
    return default_model(law, LinearFrictionPlant.rigid(), dt, pd['kp_a_per_m'],
                         pd['kd_as_per_m'])


class ILCLearnerNode(Node):
    """Stores trial k, computes Δu_{k+1} and publishes it tagged k+1."""

    def __init__(self) -> None:
        super().__init__('ilc_learner')
        p = declare_parameters(self, PARAMETERS)
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._refused = {topic: RefusalLog(self, topic, source) for topic, source in (
            (topics.REFERENCE, 'trajectory_server'), (topics.TRIAL_DATA, 'pd_controller'),
            (topics.COMMAND_TIMING, 'slider_sim'))}
        try:
            config = learner_config(p)
            store = TrialStore(p['storage_dir']) if p['storage_dir'] else None
        except (ValueError, OSError) as exc:
            raise ParameterError([f'{exc}'], self.get_fully_qualified_name()) from None
        self._learner = Learner(config, store, self._log, slider_default_model,
                                self.resolve_service_name(UNFREEZE_SERVICE))
        self._event = 'started'
        self._max_miss = p['max_command_miss_fraction']
        self._timings: dict[int, Timing] = {}     # final command timing per trial
        self._announced: set[int] = set()         # trials run in wall-clock time
        self._timing_wait: TrialData | None = None  # trial data waiting for its timing
        self._pub = self.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
        self._status_pub = self.create_publisher(LearnerStatus, LEARNER_STATUS, qos.LATCHED)
        # through the frame gate: a foreign flood is refused before deserialization
        for msg_type, topic, callback, shape in (
                (JointTrajectory, topics.REFERENCE, self._on_reference, BARE_TAG),
                (TrialData, topics.TRIAL_DATA, self._on_trial_data, TRIAL_TAGGED),
                (CommandTiming, topics.COMMAND_TIMING, self._on_command_timing, TRIAL_TAGGED)):
            gated_subscription(self, msg_type, topic, callback, qos.LATCHED_READER,
                               self._key, self._refused[topic].refuse, shape)
        self.create_service(Trigger, UNFREEZE_SERVICE, self._on_unfreeze)
        self.get_logger().info(
            f"ready: {'learning' if config.enabled else 'disabled (Δu = 0)'}, law "
            f"{config.law}: " + '; '.join(f'{j}: {st}' for j, st in zip(config.joints,
                                                                          config.settings))
            + f", joints {list(config.joints)}, storage {p['storage_dir'] or 'none'}")

    def _log(self, level: str, text: str) -> None:
        """The Learner's log (``log_levels.log_at``)."""
        log_at(self.get_logger(), level, text)

    def _on_reference(self, msg: JointTrajectory) -> None:
        lrn = self._learner
        ref = received_reference(self, msg, self._key, lrn.config.joints,
                                 self._refused[topics.REFERENCE])
        if ref is None:
            return
        if lrn.laws is not None:
            if ref.n != lrn.n or ref.dt != lrn.dt:
                self.get_logger().error(
                    f'reference changed ({lrn.n} samples at {lrn.dt} s -> {ref.n} at '
                    f'{ref.dt} s) while learning: ignored; restart the learner with a new '
                    'storage_dir to learn another reference')
            return
        try:
            first = lrn.start(ref.n, ref.dt)
        except ValueError as exc:
            raise ParameterError([f'with the reference dt {ref.dt} s: {exc}'],
                                 self.get_fully_qualified_name()) from None
        self._publish(first)

    def _on_command_timing(self, msg: CommandTiming) -> None:
        """Wall-clock trial k announced (complete false) or its final counts."""
        if not command_timing_authentic(msg, self._key):
            self._refused[topics.COMMAND_TIMING].refuse(
                f'trial {msg.trial}, frame_id {msg.header.frame_id[:40]!r}')
            return
        k = int(msg.trial)
        if not msg.complete:   # a (re)run of trial k: earlier counts are void
            self._timings.pop(k, None)
            self._announced = {j for j in self._announced if j >= k - 2} | {k}
            return
        self._timings = {j: t for j, t in self._timings.items() if j >= k - 2}
        self._timings[k] = timing_from_msg(msg)
        waiting = self._timing_wait
        if waiting is not None and waiting.trial == k:
            self._timing_wait = None
            self._on_trial_data(waiting)

    def _timing_ok(self, msg: TrialData, k: int) -> bool:
        """Trial k may be learned from as far as its command timing goes (a lockstep
        trial has none); False: refused (logged, status published) or waiting for it.
        """
        if k not in self._announced:
            return True
        timing = self._timings.get(k)
        if timing is None:
            self._timing_wait = msg
            self.get_logger().info(f'trial data {k}: waiting for its command timing '
                                   '(wall-clock plant)')
            return False
        why = timing_refusal(timing, self._max_miss)
        if why is None:
            self.get_logger().info(f'trial {k} command timing: {timing.summary()}')
            return True
        self._event = f'rejected_timing_trial_{k}'
        self.get_logger().error(
            f'trial data {k} rejected: wall-clock command timing: {why}: not learned, not '
            f'stored; Δu_{k} stays published and trial {k} is expected again')
        self._publish_status()
        return False

    def _on_trial_data(self, msg: TrialData) -> None:
        if not trial_data_authentic(msg, self._key):
            self._refused[topics.TRIAL_DATA].refuse(
                f'trial {msg.trial}, frame_id {msg.header.frame_id[:40]!r}')
            return
        try:
            data = read_trial_data(msg)
        except (CodecError, ValueError) as exc:
            self.get_logger().error(f'malformed trial data rejected: {exc}')
            return
        lrn, k = self._learner, data.trial
        if lrn.expected == k and data.health.valid and not self._timing_ok(msg, k):
            return
        out = lrn.learn(TrialInput(k, data.signals, tuple(data.joint_names), data.phase,
                                   '' if data.health.valid
                                   else f'lockstep {data.health.describe()}'))
        if out.event:
            self._event = out.event
        if not out.accepted:
            self._log(out.level, out.reason)
            if out.event:
                self._publish_status()
            return
        if out.peaks_m:
            joints = lrn.config.joints
            per_joint = '' if len(joints) == 1 else ' (' + ', '.join(
                f'{j} {v:.3e} m' for j, v in zip(joints, out.peaks_m)) + ')'
            self.get_logger().info(
                f'learned trial {k}: max |e| {max(out.peaks_m):.3e} m{per_joint}'
                + (' (excitation trial)' if data.phase == PHASE_EXCITATION else '')
                + (' (learning frozen)' if lrn.guard.frozen else '')
                + (f'; Δu_{k + 1} is the excitation input' if out.excitation else ''))
        self._publish(out)

    def _on_unfreeze(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        """``~/unfreeze``: unfreeze before the expected trial, recorded in the store."""
        response.success, response.message = self._learner.unfreeze()
        if not response.success:
            self.get_logger().warn(f'unfreeze request refused: {response.message}')
            return response
        self._event = 'unfrozen_by_request'
        self.get_logger().warn(f'learning UNFROZEN by request: {response.message}')
        self._publish_status()
        return response

    def _publish(self, out: Outcome) -> None:
        """Feedforward ``out.next_trial``: its Δu [A] (``law`` ``<law>/excitation`` for
        the model_free excitation input).
        """
        lrn = self._learner
        best = lrn.guard.best_trial
        law = lrn.config.law + (EXCITATION_LAW_SUFFIX if out.excitation else '')
        ff = FeedforwardData(out.next_trial, np.array(out.delta_u, dtype=np.float64),
                             lrn.learning_state, -1 if best is None else best, law,
                             lrn.config.joints)
        self._pub.publish(feedforward_msg(RCLPY, ff, self._key))
        self._publish_status()

    def _publish_status(self) -> None:
        self._status_pub.publish(LearnerStatus(event=self._event, **self._learner.status()))


def main(args: list[str] | None = None) -> int:
    """Run ilc_learner; exit code 1 on a bad configuration. On the events executor of
    the lockstep nodes: a SingleThreadedExecutor rebuilds its wait set for every
    message, which a foreign flood turns into most of the learner's CPU.
    """
    return run_node(ILCLearnerNode, 'ilc_learner', args, lockstep=True)


if __name__ == '__main__':
    sys.exit(main())
