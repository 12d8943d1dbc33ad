"""ilc_learner: learns Δu_{k+1} from trial k and publishes it (latched).

Thin adapter over a learning law of :mod:`ilc_controller.laws` (parameter ``law``;
default ``pd_type``, :class:`ilc_controller.ilc.PDTypeILC`) and
:class:`ilc_controller.trial_store.TrialStore`.

Several joints (``joint_names``, docs/ARCHITECTURE.md "Several joints"): one
``pd_type`` (or ``model_free``) law per joint, decoupled, with its own gains
(``<joint>.kp``, ``<joint>.kd_s``, ``<joint>.lead_samples``, ``<joint>.q_cutoff_hz``,
``<joint>.q_order``; ``<joint>.model_free_step_size``, ...); the model-based laws
(norm_optimal, gradient, inverse) have a one-joint design model, so the learner
refuses to start with them for several joints. Trial data and the reference must
name the learner's joints, in order. The divergence guard and the best trial go by
the overall max|e| (the largest over the joints); the status also gives max|e| per
joint. Δu is (n_joints, N).

Topics (relative names, see docs/ARCHITECTURE.md):
- sub ``reference`` (latched JointTrajectory): N and dt.
- sub ``ilc/trial_data`` (latched ilc_interfaces/TrialData): the whole trial k.
- pub ``ilc/feedforward`` (latched ilc_interfaces/Feedforward): Δu_k [A] for trial k.

The base of the update is the feed-forward the controller actually applied in
trial k, ``u_ff`` of its trial data: Δu_{k+1} = Q(u_ff,k + L·s_k). In an ILC trial
u_ff is the published Δu_k (a difference is warned); in an LFFC trial (``phase``
LFFC in the trial data, set by the experiment plan) it is the LFFC feed-forward, so the ILC
starts from what the LFFC learned (paper section 5). Trial data without ``u_ff``
falls back to the published Δu_k.

Model-free law (``law: model_free``, :class:`ilc_controller.laws.ModelFreeILC`): the
plan alternates ILC and EXCITATION trials (scripts/ilc_motion/experiment.py
``trial_phase``: EXCITATION right after the last PD / LFFC trial, then ILC,
EXCITATION, ...). After a PD, LFFC or ILC trial k, Feedforward k+1 is the excitation
input from the feed-forward trial k applied (u_ff,k; after the LFFC trial its u_lffc:
the ILC starts from it) and trial k's error (``law`` field ``model_free/excitation``,
``EXCITATION_LAW_SUFFIX``); after the EXCITATION trial k+1, ``set_excitation`` +
``update`` give Δu_{k+2}. An LFFC trial that follows does not apply it; its own data
gives the next excitation input. The
divergence guard and the best trial never see an EXCITATION trial (its error is
perturbed on purpose); the store keeps it with its ``phase``, and a resumed learner
whose last stored trial is not an EXCITATION trial re-arms the excitation from it.

Once the reference is known it publishes zeros tagged 0, or, with ``resume`` and a
``storage_dir`` holding trials 0..j, the stored Δu_{j+1} tagged j+1. Trial data k is
learned only when k is the next expected trial; each trial is stored (when
``storage_dir`` is set) before Δu_{k+1} is published. ``enabled: false`` keeps the
PD-only loop: every Δu is zero.

Faults (see docs/ERRORS.md):
- trial data the controller marked invalid (``health.valid`` false / ``lost > 0``:
  lockstep states were lost) is not learned nor stored: the learner logs an error,
  keeps Δu_k published and still expects trial k.
- a wall-clock trial (slider_sim ``clock_mode: wall_clock``, sub
  ``slider/command_timing``, latched ilc_interfaces/CommandTiming) whose late +
  missing commands exceed ``max_command_miss_fraction`` of N is not learned nor
  stored, as an invalid one (event ``rejected_timing_trial_<k>``). Trial data of a
  trial announced as wall-clock waits for that trial's final timing.
- divergence guard (:mod:`ilc_controller.divergence`): when max|e| grows in
  ``divergence_patience`` consecutive trials or exceeds the bound, learning stops
  and the best Δu so far (the feed-forward applied in the trial with the smallest
  max|e|, an LFFC trial's u_lffc included) is published
  for every further trial, with ``learning_state`` FROZEN and ``best_trial`` j.
  It unfreezes after ``divergence_unfreeze_after_trials`` good trials at the best Δu
  (at most ``divergence_max_unfreezes`` times), or on a call of the
  ``~/unfreeze`` service (std_srvs/Trigger); requests are recorded in the store.
- pub ``ilc/learner_status`` (latched ilc_interfaces/LearnerStatus): learning state,
  next trial, best trial and its max|e|, last max|e|, frozen at, current-limited
  samples, ``event`` (what happened last).
"""
from __future__ import annotations

import math
import sys

import numpy as np
from rclpy.node import Node
from ilc_interfaces.msg import CommandTiming, Feedforward, LearnerStatus, TrialData
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ilc_controller.divergence import DivergenceGuard, DivergenceSettings
from ilc_controller.joint_laws import JointLaws
from ilc_controller.laws import (default_model, make_law, model_from_file,
                                 multi_joint_refusal, settings_from_params)
from ilc_controller.learner_params import PARAMETERS, WIRED_LAWS  # noqa: F401 (re-exported)
from ilc_controller.trial_store import TrialStore
from ilc_motion_common import qos, topics
from ilc_motion_common.array_codec import (DISABLED, EXCITATION_LAW_SUFFIX, FROZEN, LEARNING,
                                           PHASE_EXCITATION, PHASE_ILC, PHASE_LFFC, PHASE_PD,
                                           CodecError, Feedforward as FeedforwardData,
                                           command_timing_authentic, feedforward_msg,
                                           read_trial_data, trial_data_authentic)
from ilc_motion_common.command_timing import (CommandTiming as Timing, timing_from_msg,
                                              timing_refusal)
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_guard import (KEY_PARAM_SPEC, RefusalLog, load_node_key,
                                           received_reference)
from ilc_motion_common.messages import RCLPY
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, declare_parameters,
                                      joint_values)

#: Latched status topic of the learner (ilc_interfaces/LearnerStatus).
LEARNER_STATUS = topics.LEARNER_STATUS
#: Service (std_srvs/Trigger) that unfreezes a frozen divergence guard.
UNFREEZE_SERVICE = '~/unfreeze'


class ILCLearnerNode(Node):
    """Stores trial k, computes Δu_{k+1} and publishes it tagged k+1."""

    def __init__(self) -> None:
        super().__init__('ilc_learner')
        p = declare_parameters(self, PARAMETERS)
        self._key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        self._refused = {topics.REFERENCE: RefusalLog(self, topics.REFERENCE,
                                                      'trajectory_server'),
                         topics.TRIAL_DATA: RefusalLog(self, topics.TRIAL_DATA,
                                                       'pd_controller'),
                         topics.COMMAND_TIMING: RefusalLog(self, topics.COMMAND_TIMING,
                                                           'slider_sim')}
        self._law_name = p['law']
        self._model_file = p['model_file']
        self._current_limit_a = p['current_limit_a'] if p['current_limit_a'] > 0.0 else math.inf
        self._joints = tuple(p[JOINT_NAMES_SPEC.name])
        refusal = multi_joint_refusal(self._law_name, self._joints)
        if refusal is not None:
            raise ParameterError([refusal], self.get_fully_qualified_name())
        try:
            # one law's settings per joint (pd_type: its per-joint gains)
            self._settings = [settings_from_params(self._law_name, joint_values(p, j))
                              for j in self._joints]
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._enabled = p['enabled']
        self._resume = p['resume']
        try:
            self._store = TrialStore(p['storage_dir']) if p['storage_dir'] else None
        except OSError as exc:
            raise ParameterError([f'storage_dir {p["storage_dir"]!r}: {exc}'],
                                 self.get_fully_qualified_name()) from None
        try:
            self._guard_settings = DivergenceSettings(
                p['divergence_patience'], p['divergence_bound_m'],
                p['divergence_bound_factor'], p['divergence_tolerance'],
                p['divergence_unfreeze_after_trials'], p['divergence_unfreeze_margin'],
                p['divergence_max_unfreezes'])
        except ValueError as exc:
            raise ParameterError([str(exc)], self.get_fully_qualified_name()) from None
        self._guard = DivergenceGuard(self._guard_settings)
        self._last_event = 'started'
        self._max_miss = p['max_command_miss_fraction']
        self._timings: dict[int, Timing] = {}     # final command timing per trial
        self._announced: set[int] = set()         # trials run in wall-clock time
        self._timing_wait: TrialData | None = None  # trial data waiting for its timing
        self._ilc: JointLaws | None = None   # one law per joint
        self._n = 0
        self._dt = 0.0
        self._expected: int | None = None   # next trial to learn
        self._delta_u = np.empty((len(self._joints), 0))  # Δu_k of the expected trial k
        self._peaks: dict[int, list[float]] = {}  # max|e| per joint of the learned trials
        # model_free: (k, Δu_k applied, trial k's signals) of the ILC trial whose
        # excitation input is published for trial k + 1
        self._excitation_of: tuple[int, np.ndarray, dict[str, np.ndarray]] | None = None
        self._pub = self.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
        self._status_pub = self.create_publisher(LearnerStatus, LEARNER_STATUS, qos.LATCHED)
        self.create_subscription(JointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos.LATCHED_READER)
        self.create_subscription(TrialData, topics.TRIAL_DATA, self._on_trial_data,
                                 qos.LATCHED_READER)
        self.create_subscription(CommandTiming, topics.COMMAND_TIMING,
                                 self._on_command_timing, qos.LATCHED_READER)
        self.create_service(Trigger, UNFREEZE_SERVICE, self._on_unfreeze)
        self.get_logger().info(
            f"ready: {'learning' if self._enabled else 'disabled (Δu = 0)'}, law "
            f"{self._law_name}: "
            + '; '.join(f'{j}: {st}' for j, st in zip(self._joints, self._settings))
            + ', '
            f"joints {list(self._joints)}, "
            f"storage {p['storage_dir'] or 'none'}")

    def _on_reference(self, msg: JointTrajectory) -> None:
        ref = received_reference(self, msg, self._key, self._joints,
                                 self._refused[topics.REFERENCE])
        if ref is None:
            return
        if self._ilc is not None:
            if ref.n != self._n or ref.dt != self._dt:
                self.get_logger().error(
                    f'reference changed ({self._n} samples at {self._dt} s -> {ref.n} at '
                    f'{ref.dt} s) while learning: ignored; restart the learner with a new '
                    'storage_dir to learn another reference')
            return
        try:
            self._ilc = self._make_law(ref.dt)
        except ValueError as exc:
            raise ParameterError([f'with the reference dt {ref.dt} s: {exc}'],
                                 self.get_fully_qualified_name()) from None
        self._n, self._dt = ref.n, ref.dt
        nj = len(self._joints)
        k, delta_u = 0, np.zeros((nj, ref.n))
        excitation = False   # Δu_k is a model-free excitation input
        latest = self._store.latest() if self._store is not None else None
        if latest is not None and not self._resume:
            self.get_logger().warn(f'{self._store.directory} holds trials up to {latest[0]}, '
                                   'resume is false: starting at trial 0 (they are overwritten)')
            self._store.clear_unfreeze_requests()
        elif latest is not None:
            j, stored = latest
            if stored.shape == (ref.n,) and nj == 1:
                stored = stored.reshape(1, ref.n)    # a store of the one-joint learner
            if stored.shape != (nj, ref.n):
                raise ParameterError(
                    [f'{self._store.directory}: stored Δu_{j + 1} has shape {stored.shape}, '
                     f'the reference has {ref.n} samples of joints {list(self._joints)}; use '
                     'another storage_dir or resume:=false'],
                    self.get_fully_qualified_name())
            k, delta_u = j + 1, stored
            self.get_logger().info(f'resumed from {self._store.directory}: trials 0..{j} '
                                   'stored')
            if self._enabled:
                self._replay_guard(j)
                excitation = self._rearm_excitation(j, stored)
        self._publish(k, delta_u if self._enabled else np.zeros((nj, ref.n)), excitation)

    def _rearm_excitation(self, j: int, stored: np.ndarray) -> bool:
        """Resumed after trial j (model_free): if j is a stored PD / LFFC / ILC trial
        (not EXCITATION; a store without phases: not re-armed) and the guard is not
        frozen, its Δu_{j+1} is the excitation input: compute it again from
        trial j (the law's pending state) so that the EXCITATION trial j + 1 is learned
        from. Returns True when Δu_{j+1} is that excitation input.
        """
        if not self._ilc.needs_excitation or self._guard.frozen:
            return False
        try:
            data = self._store.load(j)
        except (ValueError, FileNotFoundError) as exc:
            self.get_logger().warn(f'excitation of trial {j} not re-armed: {exc}')
            return False
        if data.get('phase') not in (PHASE_PD, PHASE_LFFC, PHASE_ILC):
            return False
        shape = (len(self._joints), self._n)
        signals = {name: np.asarray(v) for name, v in data.items()
                   if name not in ('next_delta_u', 'trial', 'phase')}
        base = _rows(data['u_ff'], shape) if 'u_ff' in data else None
        if base is None:
            self.get_logger().warn(f'excitation of trial {j} not re-armed: no u_ff stored')
            return False
        try:
            again = self._ilc.excitation_input(base, signals)
        except ValueError as exc:
            self.get_logger().warn(f'excitation of trial {j} not re-armed: {exc}')
            return False
        if not np.allclose(again, stored, rtol=0.0, atol=1e-12):
            self.get_logger().warn(f'excitation of trial {j} not re-armed: the stored Δu_'
                                   f'{j + 1} is not its excitation input')
            return False
        self._excitation_of = (j, base, signals)
        self.get_logger().info(f'resumed after trial {j}: Δu_{j + 1} is its excitation '
                               'input (model_free)')
        return True

    def _make_law(self, dt: float) -> JointLaws:
        """The learning law of each joint for trials at ``dt`` [s] (its design model
        first; several joints: pd_type or model_free only, checked at start).
        """
        model = None
        if self._model_file:
            model = model_from_file(self._law_name, self._model_file, dt)
        elif self._law_name != 'pd_type':
            from ilc_controller.pd_controller_node import PARAMETERS as PD
            from ilc_model.slider import LinearFrictionPlant
            pd = {spec.name: spec.default for spec in PD}
            model = default_model(self._law_name, LinearFrictionPlant.rigid(), dt,
                                  pd['kp_a_per_m'], pd['kd_as_per_m'])
        return JointLaws([make_law(self._law_name, settings, model, dt, self._current_limit_a)
                          for settings in self._settings], self._joints)

    def _replay_guard(self, last: int) -> None:
        """Rebuild the divergence guard from the stored trials 0..last and the recorded
        unfreeze requests.
        """
        try:
            requests = self._store.unfreeze_requests()
        except ValueError as exc:
            self.get_logger().error(f'unfreeze requests not replayed: {exc}')
            requests = []
        observations = []
        shape = (len(self._joints), self._n)
        delta_u = np.zeros(shape)
        for j in range(last + 1):
            try:
                data = self._store.load(j)
            except (ValueError, FileNotFoundError) as exc:
                self.get_logger().warn(f'divergence guard not rebuilt past trial {j}: {exc}')
                requests = [r for r in requests if r < j]
                break
            e = _rows(data.get('e', np.empty(0)), shape)
            applied = _rows(data['u_ff'], shape) if 'u_ff' in data else delta_u
            if applied is None:
                applied = delta_u
            # an excitation trial (model_free) is not a trial of the guard
            if e is not None and data.get('phase') != PHASE_EXCITATION:
                self._peaks[j] = np.max(np.abs(e), axis=1).tolist()
                observations.append((j, float(np.max(np.abs(e))), applied))
            stored = _rows(data['next_delta_u'], shape)
            delta_u = stored if stored is not None else np.zeros(shape)
        self._guard = DivergenceGuard.replay(self._guard_settings, observations, requests)
        if self._guard.frozen:
            self.get_logger().warn(
                f'learning FROZEN (from the stored trials): {self._guard.reason}; the best '
                f'Δu (trial {self._guard.best_trial}) is published for every trial')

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
        self._last_event = f'rejected_timing_trial_{k}'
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
            k, trial, health = data.trial, data.signals, data.health
        except (CodecError, ValueError) as exc:
            self.get_logger().error(f'malformed trial data rejected: {exc}')
            return
        if self._expected is None:
            self.get_logger().error(f'trial data {k} before the reference: ignored')
            return
        if k < self._expected:
            self.get_logger().info(f'trial {k} already learned: ignored')
            return
        if k > self._expected:
            self.get_logger().error(f'trial data {k} rejected: expected trial {self._expected}')
            return
        if not health.valid:
            self._last_event = f'rejected_invalid_trial_{k}'
            self.get_logger().error(
                f'trial data {k} rejected: the controller marked it invalid (lockstep '
                f'{health.describe()}): not learned, not stored; Δu_{k} stays published '
                f'and trial {k} is expected again')
            self._publish_status()
            return
        if data.joint_names != self._joints:
            self.get_logger().error(
                f'trial data {k} rejected: its joint_names {list(data.joint_names)} are not '
                f"the learner's joint_names {list(self._joints)}: not learned, not stored")
            return
        if not self._timing_ok(msg, k):
            return
        wrong = [f'{name} has {value.shape[-1]}' for name, value in trial.items()
                 if value.shape[-1] != self._n]
        if wrong:
            self.get_logger().error(f'trial data {k} rejected: {", ".join(wrong)} samples, '
                                    f'the reference has {self._n}')
            return
        bad = [name for name, value in trial.items() if not np.all(np.isfinite(value))]
        if bad:
            self._last_event = f'rejected_nonfinite_trial_{k}'
            self.get_logger().error(f'trial data {k} rejected: non-finite values in '
                                    f'{", ".join(bad)}: not learned, not stored')
            self._publish_status()
            return
        # The base of the update: the feed-forward the controller applied in trial k.
        lffc_trial = data.phase == PHASE_LFFC
        if 'u_ff' in trial:
            base = np.array(trial['u_ff'], dtype=np.float64)
            if lffc_trial:
                self.get_logger().info(
                    f'ILC initialised from the LFFC feed-forward of trial {k} (max |u_ff| '
                    f'{float(np.max(np.abs(base), initial=0.0)):.3e} A; the published '
                    f'Δu_{k} was not applied)')
            elif not np.allclose(base, self._delta_u, rtol=0.0, atol=1e-12):
                self.get_logger().warn(f'trial {k}: the u_ff the controller applied differs '
                                       f'from the Δu_{k} published (max diff '
                                       f'{float(np.max(np.abs(base - self._delta_u))):.3e} A); '
                                       'learning from the applied u_ff')
        else:
            base = self._delta_u
        e = trial.get('e')
        peak = float(np.max(np.abs(e))) if e is not None else None   # over every joint
        if e is not None:
            self._peaks[k] = np.max(np.abs(e), axis=1).tolist()
            for old in [j for j in self._peaks if j < k - 1 and j != self._guard.best_trial]:
                del self._peaks[old]
        excitation = False   # Feedforward k + 1 is an excitation input
        if self._enabled and data.phase == PHASE_EXCITATION:
            # model_free: the extra trial; not a trial of the guard (perturbed on purpose)
            next_du = self._learn_excitation(k, trial)
            if next_du is None:
                return
        elif self._enabled:
            guard = self._guard
            was_frozen = guard.frozen
            model_free = self._ilc.needs_excitation
            # Update first (also while frozen: the guard may unfreeze on this trial):
            # a trial the law rejects must not enter the guard's history.
            try:
                if model_free:   # its excitation trial comes next
                    candidate = self._ilc.excitation_input(base, trial)
                else:
                    candidate = self._ilc.update(base, trial)
            except ValueError as exc:
                self.get_logger().error(f'trial data {k} rejected: {exc}')
                return
            self._excitation_of = None
            decision = None
            if peak is not None:
                decision = guard.observe(k, peak, base)
            if decision is not None and decision.frozen:
                next_du = decision.best_delta_u
                if decision.tripped_now:
                    self._last_event = f'diverged_at_trial_{k}'
                    self.get_logger().warn(
                        f'DIVERGENCE: {decision.reason}. Learning STOPPED: publishing the '
                        f'best Δu so far (from trial {decision.best_trial}, max|e| '
                        f'{decision.best_max_abs_error_m:.3e} m) tagged {k + 1} and for '
                        f'every further trial; {self._way_out()}')
                elif was_frozen:
                    self.get_logger().warn(
                        f'trial {k}: learning frozen ({guard.reason}); Δu_{k + 1} = the '
                        f'best Δu (trial {decision.best_trial}); {self._way_out()}',
                        throttle_duration_sec=10.0)
            else:
                next_du = candidate
                self._last_event = f'learned_trial_{k}'
                if model_free:
                    excitation = True
                    self._excitation_of = (k, np.array(base, dtype=np.float64),
                                           {n: np.array(v) for n, v in trial.items()})
                if decision is not None and decision.unfrozen_now:
                    self._last_event = f'unfrozen_after_trial_{k}'
                    self.get_logger().warn(
                        f'learning UNFROZEN after trial {k}: {decision.good_run} good trials '
                        f'at the best Δu (trial {decision.best_trial}, max|e| '
                        f'{decision.best_max_abs_error_m:.3e} m); learning goes on from it '
                        f'(automatic unfreeze {guard.auto_unfreezes} of '
                        f'{guard.settings.max_unfreezes})')
        else:
            next_du = np.zeros((len(self._joints), self._n))
            self._last_event = f'stored_trial_{k}'
        if self._store is not None:
            self._store.save(k, trial, next_du, data.phase)
        if peak is not None:
            per_joint = '' if len(self._joints) == 1 else ' (' + ', '.join(
                f'{j} {v:.3e} m' for j, v in zip(self._joints, self._peaks[k])) + ')'
            self.get_logger().info(f'learned trial {k}: max |e| {peak:.3e} m{per_joint}'
                                   + (' (excitation trial)' if data.phase == PHASE_EXCITATION
                                      else '')
                                   + (' (learning frozen)' if self._guard.frozen else '')
                                   + (f'; Δu_{k + 1} is the excitation input' if excitation
                                      else ''))
        self._publish(k + 1, next_du, excitation)

    def _learn_excitation(self, k: int, trial: dict[str, np.ndarray]) -> np.ndarray | None:
        """Δu_{k+1} after the EXCITATION trial k: the model-free update of trial k − 1
        with this trial's data; without a pending excitation of trial k − 1 (the guard
        was frozen, or the law needs none) the Δu_k applied is kept. None: rejected.
        """
        pending, self._excitation_of = self._excitation_of, None
        if pending is None or pending[0] != k - 1:
            self._last_event = f'excitation_trial_{k}_unused'
            self.get_logger().warn(
                f'trial {k} is an excitation trial but no excitation input of trial {k - 1} '
                f'was published (law {self._law_name}'
                + (', learning frozen' if self._guard.frozen else '')
                + f'): not learned from; Δu_{k + 1} = the Δu_{k} applied')
            return np.array(self._delta_u, dtype=np.float64)
        _, base, trial_k = pending
        try:
            self._ilc.set_excitation(trial)
            next_du = self._ilc.update(base, trial_k)
        except ValueError as exc:
            self._excitation_of = pending      # trial k may come again
            self.get_logger().error(f'trial data {k} (excitation) rejected: {exc}')
            return None
        self._last_event = f'learned_excitation_trial_{k}'
        return next_du

    def _way_out(self) -> str:
        """How a frozen guard gets unfrozen, for the log."""
        g = self._guard
        auto = (f'it unfreezes after {g.settings.unfreeze_after_trials} good trials at it '
                f'({g.good_run} so far)' if g.auto_unfreeze_left
                else 'no automatic unfreeze left')
        return (f'{auto}, or call {self.resolve_service_name(UNFREEZE_SERVICE)}; fix the '
                'learning gains / lead / Q-filter if it diverges again')

    def _on_unfreeze(self, request: Trigger.Request,
                     response: Trigger.Response) -> Trigger.Response:
        """``~/unfreeze``: unfreeze before the expected trial, recorded in the store."""
        k = self._expected
        if not self._enabled or k is None or not self._guard.frozen:
            response.success = False
            response.message = ('learning is disabled (enabled: false)' if not self._enabled
                                else f'not frozen: learning goes on (next trial {k})')
            self.get_logger().warn(f'unfreeze request refused: {response.message}')
            return response
        reason, best = self._guard.reason, self._guard.best_trial
        if self._store is not None:
            try:
                self._store.record_unfreeze_request(k)
            except (OSError, ValueError) as exc:
                response.success = False
                response.message = f'not unfrozen: could not record the request: {exc}'
                self.get_logger().error(f'unfreeze request refused: {response.message}')
                return response
        self._guard.unfreeze(k)
        self._last_event = 'unfrozen_by_request'
        response.success = True
        response.message = (f'unfrozen before trial {k} (was frozen: {reason}); trial {k} '
                            f'runs with the best Δu (trial {best}) and is learned from')
        self.get_logger().warn(f'learning UNFROZEN by request: {response.message}')
        self._publish_status()
        return response

    def _learning_state(self) -> int:
        """LEARNING / FROZEN / DISABLED (ilc_interfaces/Feedforward)."""
        if not self._enabled:
            return DISABLED
        return FROZEN if self._guard.frozen else LEARNING

    def _publish(self, k: int, delta_u: np.ndarray, excitation: bool = False) -> None:
        """Feedforward k: Δu_k [A]; ``excitation``: it is the model-free law's
        excitation input (``law`` field ``<law>/excitation``).
        """
        self._expected = k
        self._delta_u = np.array(delta_u, dtype=np.float64)
        g = self._guard
        law = self._law_name + (EXCITATION_LAW_SUFFIX if excitation else '')
        ff = FeedforwardData(k, self._delta_u, self._learning_state(),
                             -1 if g.best_trial is None else g.best_trial, law,
                             self._joints)
        self._pub.publish(feedforward_msg(RCLPY, ff, self._key))
        self._publish_status()

    def _publish_status(self) -> None:
        g = self._guard
        limited = self._ilc.limited_samples if self._ilc is not None else 0
        # NaN per joint = none yet: never an empty float64[] (rosbags 0.11.9 cannot
        # decode an empty float64 sequence as Fast-CDR writes it)
        none = [math.nan] * len(self._joints)
        last = self._peaks.get(g.history[-1][0], none) if g.history else none
        best = self._peaks.get(g.best_trial, none) if g.best_trial is not None else none
        self._status_pub.publish(LearnerStatus(
            learning_state=self._learning_state(),
            next_trial=0 if self._expected is None else self._expected,
            best_trial=-1 if g.best_trial is None else g.best_trial,
            best_max_abs_error_m=(math.nan if g.best_trial is None
                                  else float(g.best_max_abs_error_m)),
            last_max_abs_error_m=float(g.history[-1][1]) if g.history else math.nan,
            frozen_at_trial=g.tripped_at if g.frozen else -1, law=self._law_name,
            current_limit_active_samples=int(limited), event=self._last_event,
            joint_names=list(self._joints), best_max_abs_error_per_joint_m=best,
            last_max_abs_error_per_joint_m=last))


def _rows(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray | None:
    """A stored per-joint array as ``shape`` (n_joints, N) (a one-joint store's 1-D
    arrays included), None if it does not fit.
    """
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1 and shape[0] == 1:
        arr = arr.reshape(1, -1)
    return arr if arr.shape == shape else None


def main(args: list[str] | None = None) -> int:
    """Run ilc_learner; exit code 1 on a bad configuration."""
    return run_node(ILCLearnerNode, 'ilc_learner', args)


if __name__ == '__main__':
    sys.exit(main())
