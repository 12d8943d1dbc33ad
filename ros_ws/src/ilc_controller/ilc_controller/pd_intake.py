"""pd_controller's once-per-trial inputs (:class:`PDIntake`, a part of
:class:`ilc_controller.pd_controller_node.PDControllerNode`): the reference, the
feed-forward Δu_k and ``trial/start``, through the frame gate
(:func:`ilc_motion_common.graph_guard.gated_subscription`) and the tag checks, and the
arming of the pending trial once all three are here (:mod:`ilc_controller.pd_arming`).
The rules are in the node's module docstring.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from ilc_interfaces.msg import Feedforward, TrialStart
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.feedforward_book import Offer
from ilc_controller.pd_arming import Arming
from ilc_controller.trial_record import Phase
from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import (PHASE_NAMES, CodecError, feedforward_authentic,
                                           read_feedforward, read_trial_start)
from ilc_motion_common.frame_gate import BARE_TAG, TRIAL_TAGGED
from ilc_motion_common.graph_guard import gated_subscription, received_reference


class PDIntake:
    """The reference, feed-forward and trial/start callbacks of pd_controller, on the
    node's attributes (set by its constructor) and its ``get_logger`` and ``_lffc_text``.
    """

    _key: Any
    _refused: dict[str, Any]
    _desk: Any
    _ff: Any
    _tc: Any
    _joints: tuple[str, ...]
    _joint_list: list[str]
    _one: bool
    _ff_conflict_log: Any
    ignored_states: int
    late_states: int

    def _subscribe_steering(self) -> None:
        """The steering topics through the frame gate: a foreign flood is refused
        before deserialization (graph_guard.gated_subscription).
        """
        for msg_type, topic, callback, profile, shape in (
                (JointTrajectory, topics.REFERENCE, self._on_reference, qos.LATCHED_READER,
                 BARE_TAG),
                (Feedforward, topics.FEEDFORWARD, self._on_feedforward, qos.LATCHED_READER,
                 TRIAL_TAGGED),
                (TrialStart, topics.TRIAL_START, self._on_trial_start, qos.STREAM,
                 TRIAL_TAGGED)):
            gated_subscription(self, msg_type, topic, callback, profile, self._key,
                               self._refused[topic].refuse, shape)

    def _on_reference(self, msg: JointTrajectory) -> None:
        ref = received_reference(self, msg, self._key, self._joints,
                                 self._refused[topics.REFERENCE])
        if ref is None:
            return
        self._desk.reference = ref
        n = ref.n
        for k, length in self._ff.drop_other_lengths(n):
            self.get_logger().error(f'feed-forward tagged {k} has {length} '
                                    f'values per joint but the new reference has {n}: dropped')
        self.get_logger().info(f'reference: {n} samples, dt {ref.dt} s')
        self._try_arm()

    def _on_feedforward(self, msg: Feedforward) -> None:
        held = f'keeping the ones tagged {sorted(self._ff.held)}'
        if not feedforward_authentic(msg, self._key):
            self._refused[topics.FEEDFORWARD].refuse(
                f'trial {msg.trial}, frame_id {msg.header.frame_id[:40]!r}')
            return
        try:
            ff = read_feedforward(msg)
            k, values = ff.trial, ff.values
        except CodecError as exc:
            self.get_logger().error(f'feed-forward rejected (malformed: {exc}); {held}')
            return
        if ff.joint_names != self._joints:
            self.get_logger().error(f'feed-forward tagged {k} rejected: its joint_names '
                                    f"{list(ff.joint_names)} are not the controller's "
                                    f'joint_names {self._joint_list}; {held}')
            return
        try:
            ref = self._desk.reference
            peak = self._tc.check_feedforward(values, None if ref is None else ref.n)
        except ValueError as exc:
            self.get_logger().error(f'feed-forward tagged {k} rejected: {exc}; {held}')
            return
        if self._ff.offer(k, values) is Offer.REFUSED:
            self._log_refused_feedforward(k, values)
            return
        self.get_logger().info(f'feed-forward tagged {k}: {values.shape[1]} values'
                               + (f' x {values.shape[0]} joints' if not self._one else '')
                               + f', max |Δu| {peak:.3e} A')
        pending = self._desk.pending
        if pending is not None and k != pending:
            self.get_logger().warn(f'feed-forward tagged {k} held; trial {pending} still '
                                   f'waits for the feed-forward tagged {pending}')
        self._try_arm()

    def _log_refused_feedforward(self, k: int, values: np.ndarray) -> None:
        """A second, different Δu_k ``values`` [A] was refused: WARN (throttled)."""
        if self._ff_conflict_log.due():
            self.get_logger().warn(
                f'REFUSED a second, different feed-forward tagged {k} (max |Δu| '
                f'{float(np.max(np.abs(values), initial=0.0)):.3e} A; {self._ff.refused(k)} '
                f'for trial {k}): the first valid Δu_{k} stands; '
                f'{self._refused[topics.FEEDFORWARD].suspects()}')

    def _on_trial_start(self, msg: TrialStart) -> None:
        try:
            start = read_trial_start(msg, self._key)
        except ValueError as exc:
            self._refused[topics.TRIAL_START].refuse(str(exc))
            return
        k = start.trial
        refusal = self._desk.start(k, start.seq, start.phase)
        if refusal is not None:
            kind, text = refusal
            if kind == 'phase':
                self.get_logger().error(text)
            else:
                self._refused[topics.TRIAL_START].refuse(text)
            return
        tc = self._tc
        if tc.active:
            self.get_logger().warn(f'trial {k} starts while trial {tc.trial} was at sample '
                                   f'{tc.next_sample}: abandoned')
            tc.abandon()
        self.late_states = 0
        self._try_arm()

    def _try_arm(self) -> None:
        """Start the pending trial once the reference and Δu tagged k are here."""
        if self._tc.active:
            return
        got = self._desk.take()
        if not isinstance(got, Arming):
            # info, not warn: the learner's Δu may simply not be here yet (the
            # orchestrator saw it first); a wrong tag arriving is warned in
            # _on_feedforward.
            if got is not None:
                self.get_logger().info(got)
            return
        # The trial captures its data: later reference / Δu messages apply to the next trial.
        k, ref, ff, phase = got
        try:
            self._tc.arm(k, ref, ff, phase)
        except ValueError as exc:
            self.get_logger().error(f'trial {k} not armed: {exc}')
            return
        if phase is Phase.LFFC:
            self.get_logger().info(
                f'trial {k}: LFFC + PD (phase lffc in trial/start): the LFFC '
                f'feed-forward replaces Δu_{k} in this trial (Δu_{k} is not applied); '
                f'start parameters {self._lffc_text()}')
        self.ignored_states = 0
        self.get_logger().info(f'trial {k} armed: {ref.n} samples, feed-forward tagged {k}, '
                               f'phase {PHASE_NAMES[phase]}')
