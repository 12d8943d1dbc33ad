"""The orchestrator's control node: publishes ``trial/start``, follows the reference,
the trial data and the feed-forward (only messages tagged with the run's graph key).

One Δu per trial: the first tagged feed-forward of trial k stands (as in
pd_controller); a different one tagged k later is not taken, it is counted in
:attr:`_Control.conflicting_feedforwards` (the same values again, a latched
re-delivery, are not).
"""
from __future__ import annotations

import math
import threading
import time
from functools import partial
from typing import Any, Callable

import numpy as np
from ilc_motion_common import topics
from ilc_motion_common.throttle import Throttle

from .experiment import ORCHESTRATOR_NODE, trial_phase

#: Tolerance when comparing the applied feed-forward with the learner's Δu_k [A].
_FEEDFORWARD_ATOL_A = 1e-12


class _Control:
    """Publishes ``trial/start`` (with the plan's phase, ``phase_of(k)``); follows
    reference, trial data and feed-forward.
    """

    def __init__(self, context: Any, key: Any = None,
                 phase_of: Callable[[int], int] | None = None,
                 joint_names: Any = None) -> None:
        import rclpy
        from ilc_interfaces.msg import (CommandTiming, Feedforward, LearnerStatus, TrialData,
                                        TrialStart)
        from trajectory_msgs.msg import JointTrajectory

        from ilc_motion_common import qos, topics
        from ilc_motion_common.frame_gate import BARE_TAG, TRIAL_TAGGED
        from ilc_motion_common.graph_guard import gated_subscription
        self._key = key                     # GraphKey: only tagged messages count
        self.joint_names = tuple(joint_names or (topics.SLIDER_JOINT,))  # the run's joints
        self._start_seq = 0
        self._phase_of = phase_of or (lambda k: trial_phase(k, 0))
        self.node = rclpy.create_node(ORCHESTRATOR_NODE, context=context)
        self._cond = threading.Condition()
        self.reference: Any = None          # ReferenceArrays
        self.reference_count = 0            # references received (a restart re-sends it)
        self.reference_error: str | None = None
        self.trial_data: dict[int, dict[str, np.ndarray]] = {}
        self.trial_phase: dict[int, int] = {}   # phase trial data k echoed (PHASE_*)
        self.trial_data_time: dict[int, float] = {}
        self.feedforward_tags: list[int] = []
        self.feedforwards: dict[int, np.ndarray] = {}      # the first Δu_k by tag
        self.conflicting_feedforwards: dict[int, int] = {}  # later, different Δu_k by tag
        self._refusals: dict[str, Throttle] = {}
        self.command_timings: dict[int, Any] = {}  # wall clock: trial k's final CommandTiming
        self.learner_events: list[str] = []  # LearnerStatus.event, newest last (the last 16)
        self.start_pub = self.node.create_publisher(TrialStart, topics.TRIAL_START,
                                                    qos.BY_TOPIC[topics.TRIAL_START])
        # through the frame gate: a foreign flood is refused before deserialization
        for msg_type, topic, callback, shape in (
                (JointTrajectory, topics.REFERENCE, self._on_reference, BARE_TAG),
                (TrialData, topics.TRIAL_DATA, self._on_trial, TRIAL_TAGGED),
                (Feedforward, topics.FEEDFORWARD, self._on_ff, TRIAL_TAGGED),
                (CommandTiming, topics.COMMAND_TIMING, self._on_timing, TRIAL_TAGGED)):
            gated_subscription(self.node, msg_type, topic, callback, qos.LATCHED_READER,
                               key, partial(self._refuse, topic), shape)
        self.node.create_subscription(LearnerStatus, topics.LEARNER_STATUS,
                                      self._on_learner_status, qos.LATCHED_READER)

    def _on_reference(self, msg: Any) -> None:
        from ilc_motion_common.reference_msg import (ReferenceAuthError,
                                                     ReferenceMessageError, reference_from_msg)
        try:
            ref = reference_from_msg(msg, self._key, self.joint_names)
        except ReferenceAuthError as exc:
            self._refuse(topics.REFERENCE, str(exc))
            return
        except ReferenceMessageError as exc:
            with self._cond:
                self.reference_error = str(exc)
            return
        with self._cond:
            self.reference = ref
            self.reference_count += 1
            self._cond.notify_all()

    def _refuse(self, topic: str, what: str) -> None:
        throttle = self._refusals.setdefault(topic, Throttle(period_s=1.0))
        if throttle.due():
            self.node.get_logger().error(f"REFUSED {topic} without the graph key's tag: "
                                         f'{what} ({throttle.calls} refused)')

    def _on_trial(self, msg: Any) -> None:
        from ilc_motion_common.array_codec import (CodecError, read_trial_data,
                                                   trial_data_authentic)
        if not trial_data_authentic(msg, self._key):
            self._refuse(topics.TRIAL_DATA, 'bad tag')
            return
        try:
            trial = read_trial_data(msg)
        except CodecError as exc:
            self.node.get_logger().error(f'malformed trial data: {exc}')
            return
        k = trial.trial
        with self._cond:
            if tuple(trial.joint_names) != self.joint_names:
                self.node.get_logger().error(
                    f'trial data {k} names the joints {list(trial.joint_names)}, the run '
                    f'{list(self.joint_names)}: ignored')
                return
            self.trial_data[k] = trial.signals   # t (N,), the others (n_joints, N)
            self.trial_phase[k] = trial.phase
            self.trial_data_time[k] = time.monotonic()
            self._cond.notify_all()

    def _on_ff(self, msg: Any) -> None:
        from ilc_motion_common.array_codec import (CodecError, feedforward_authentic,
                                                   read_feedforward)
        if not feedforward_authentic(msg, self._key):
            self._refuse(topics.FEEDFORWARD, 'bad tag')
            return
        try:
            ff = read_feedforward(msg)
            k, values = ff.trial, ff.values
        except CodecError as exc:
            self.node.get_logger().error(f'malformed feed-forward: {exc}')
            return
        with self._cond:
            first = self.feedforwards.get(k)
            if first is not None and (first.shape != values.shape
                                      or not np.array_equal(first, values)):
                self.conflicting_feedforwards[k] = self.conflicting_feedforwards.get(k, 0) + 1
                self.node.get_logger().warn(
                    f'a second, different feed-forward tagged {k} ignored: the first one '
                    f'stands ({self.conflicting_feedforwards[k]} for trial {k})')
                return
            # the same Δu_k again (a restarted learner, a latched re-delivery) still
            # counts as a feed-forward received (feedforward_mark)
            self.feedforward_tags.append(k)
            if first is None:
                self.feedforwards[k] = np.array(values, copy=True)  # (n_joints, N)
            for old in sorted(self.feedforwards)[:-4]:
                del self.feedforwards[old]
            self._cond.notify_all()

    def _on_timing(self, msg: Any) -> None:
        from ilc_motion_common.array_codec import command_timing_authentic
        from ilc_motion_common.command_timing import timing_from_msg
        if not command_timing_authentic(msg, self._key):
            self._refuse(topics.COMMAND_TIMING, 'bad tag')
            return
        k = int(msg.trial)
        with self._cond:
            if msg.complete:
                self.command_timings[k] = timing_from_msg(msg)
                for old in sorted(self.command_timings)[:-4]:
                    del self.command_timings[old]
            else:  # a (re)run of trial k: earlier counts are void
                self.command_timings.pop(k, None)
            self._cond.notify_all()

    def _on_learner_status(self, msg: Any) -> None:
        with self._cond:
            self.learner_events = (self.learner_events + [str(msg.event)])[-16:]
            self._cond.notify_all()

    def has_feedforward(self, k: int) -> bool:
        with self._cond:
            return k in self.feedforward_tags

    def feedforward_mark(self) -> int:
        """Feed-forward messages received so far (for :meth:`tags_since`)."""
        with self._cond:
            return len(self.feedforward_tags)

    def tags_since(self, mark: int) -> list[int]:
        """Tags of the feed-forwards received after :meth:`feedforward_mark` was ``mark``."""
        with self._cond:
            return list(self.feedforward_tags[mark:])

    def forget_trial(self, k: int) -> None:
        """Drop trial k's data (a rerun of trial k waits for fresh data)."""
        with self._cond:
            self.trial_data.pop(k, None)
            self.trial_data_time.pop(k, None)
            self.trial_phase.pop(k, None)
            self.command_timings.pop(k, None)

    def forget_trials_before(self, k: int) -> None:
        """Drop the data of trials < k (8·N doubles each: a long run must not grow)."""
        with self._cond:
            for old in [j for j in self.trial_data if j < k]:
                del self.trial_data[old]
                self.trial_data_time.pop(old, None)
                self.trial_phase.pop(old, None)

    def endpoint_gids(self, topic: str, kind: str, node_name: str) -> set[tuple[int, ...]]:
        """GIDs of ``node_name``'s publishers (``kind='pub'``) or subscriptions on
        ``topic``. A killed process's endpoints stay in the graph until its DDS lease
        ends (~20 s with Fast DDS): a restarted node is recognised by new GIDs.
        """
        name = self.node.resolve_topic_name(topic)
        infos = (self.node.get_publishers_info_by_topic(name) if kind == 'pub'
                 else self.node.get_subscriptions_info_by_topic(name))
        return {tuple(info.endpoint_gid) for info in infos if info.node_name == node_name}

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float,
                 check: Callable[[], None] | None = None, poll_s: float = 0.05) -> bool:
        """Wait until ``predicate()`` (under the lock); call ``check()`` every ``poll_s``
        (raises to abort, e.g. a node died). Returns False on timeout.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(min(poll_s, remaining))
                if check is not None:
                    self._cond.release()
                    try:
                        check()
                    finally:
                        self._cond.acquire()
        return True

    def node_names_on(self, topic: str, kind: str) -> set[str]:
        """Names of the nodes publishing (``kind='pub'``) or subscribing to ``topic``."""
        name = self.node.resolve_topic_name(topic)
        infos = (self.node.get_publishers_info_by_topic(name) if kind == 'pub'
                 else self.node.get_subscriptions_info_by_topic(name))
        return {info.node_name for info in infos}

    def publish_start(self, k: int, n_samples: int) -> None:
        """``trial/start`` k of N samples in the plan's phase, with the next seq, tagged."""
        from ilc_motion_common.graph_guard import trial_start_msg
        self._start_seq += 1   # the attempt the start begins (graph_auth.sample_attempt)
        self.start_pub.publish(trial_start_msg(k, self._start_seq, n_samples, self._key,
                                               self._phase_of(k)))

    @property
    def next_attempt(self) -> int:
        """The attempt id the next :meth:`publish_start` begins: its seq (the plant and
        the controller tag the attempt's samples ``"<k>.<seq>:<tag>"``).
        """
        return self._start_seq + 1


def learners_record(storage_dir: str, k: int, shape: tuple[int, ...]) -> np.ndarray | None:
    """Δu_k [A] as the learner recorded it in its trial store ``storage_dir``
    (:class:`ilc_controller.trial_store.TrialStore`, written before it publishes Δu_k):
    zeros for k = 0 (the learner publishes zeros tagged 0), trial k − 1's
    ``next_delta_u`` otherwise, as ``shape`` (a one-joint store's 1-D array included).
    None without a store or a stored trial k − 1, or when it does not fit ``shape``.
    """
    if not storage_dir:
        return None
    if k == 0:
        return np.zeros(shape)
    from ilc_controller.trial_store import TrialStore
    path = TrialStore(storage_dir).path(k - 1)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = np.array(data['next_delta_u'], dtype=np.float64)
    except (OSError, ValueError, KeyError):
        return None
    return stored.reshape(shape) if stored.size == int(np.prod(shape)) else None


def foreign_feedforward(control: Any, k: int, storage_dir: str) -> str | None:
    """Why trial k did not apply the learner's Δu_k [A] (None when it did): an ILC / PD
    / EXCITATION trial's applied ``u_ff`` (``control.trial_data[k]``) must be Δu_k as the
    learner's trial store ``storage_dir`` holds it (:func:`learners_record`; an
    EXCITATION trial's Δu_k is the model-free law's excitation input, published by the
    learner as Feedforward k), without a store the first tagged Δu_k
    (``control.feedforwards``); an LFFC trial applies its own u_lffc.
    """
    from ilc_motion_common.array_codec import PHASE_LFFC
    if control.trial_phase.get(k) == PHASE_LFFC:
        return None
    applied = control.trial_data[k].get('u_ff')
    if applied is None:
        return None
    # the learner's own record, never the last Δu_k that arrived (any node with the
    # key can send one)
    learned = learners_record(storage_dir, k, applied.shape)
    if learned is None:
        learned = control.feedforwards.get(k)
    if learned is not None and learned.shape == applied.shape and np.allclose(
            applied, learned, rtol=0.0, atol=_FEEDFORWARD_ATOL_A, equal_nan=False):
        return None
    diff = (float(np.max(np.abs(applied - learned)))
            if learned is not None and learned.shape == applied.shape else math.nan)
    return (f"trial {k} applied a feed-forward that is not the learner's Δu_{k} "
            f'(max |difference| {diff:.3e} A, max |u_ff| '
            f'{float(np.max(np.abs(applied))):.3e} A)')
