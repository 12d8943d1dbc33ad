"""The ILC learner: trial k in, Δu_{k+1} out (pure numpy, no rclpy).

One class behind every way of learning: the live ``ilc_learner`` (lockstep trial
data), the live ``jtc_learner`` (/joint_states through a JointTrajectoryController)
and ``scripts/learn_from_bag.py`` (a recorded trial) are adapters that turn their
input into a :class:`TrialInput` and publish / write what :meth:`Learner.learn` gives.

:meth:`Learner.start` (once the reference's N and dt are known) builds one law per
joint, or one MIMO law over all joints (:func:`ilc_controller.joint_laws.joint_laws`;
a model-based law reads ``model_file``
or the adapter's default model) and, with ``resume`` and a trial store holding trials
0..j, resumes at trial j + 1 (the divergence guard replayed, a model_free excitation
re-armed: :mod:`ilc_controller.learner_resume`). :meth:`Learner.learn` takes trial k
and returns an :class:`Outcome`: accepted (Δu_{k+1}, the trial stored) or refused with
the reason (the same trial k is expected again; nothing stored).

Rules, in order: a trial before the start, already learned (k < expected) or ahead
(k > expected) is refused; so is one the source marked invalid
(``TrialInput.invalid``), one naming other joints, with another number of samples
or with non-finite values. The base of the update is the feed-forward the trial
applied (``u_ff``; the Δu_k published if absent): Δu_{k+1} = law(u_ff,k, trial k).
The divergence guard (:mod:`ilc_controller.divergence`) sees max|e| over every joint;
while it is frozen Δu_{k+1} is the best Δu so far. A model_free law: after an
ILC / PD / LFFC trial Δu_{k+1} is the excitation input (``Outcome.excitation``), after
the EXCITATION trial its update (the guard never sees an EXCITATION trial).
``enabled`` false: every Δu is zero, trials are stored.

Units: Δu in the actuator's unit (A for the slider's current, N or N·m for a JTC's
effort); e = r − y [m or rad].
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ilc_controller.divergence import DivergenceGuard
from ilc_controller.joint_laws import CoupledLaw, JointLaws, joint_laws
from ilc_controller.laws import MODEL_LAWS, model_from_file
from ilc_controller.learner_settings import LearnerConfig, learner_config
from ilc_controller.learner_resume import rearm_excitation, replay_guard
from ilc_controller.trial_store import TrialStore
from ilc_motion_common.array_codec import (DISABLED, FROZEN, LEARNING, PHASE_EXCITATION,
                                           PHASE_ILC, PHASE_LFFC)

__all__ = ['Learner', 'LearnerConfig', 'TrialInput', 'Outcome', 'learner_config', 'Log']

#: ``log(level, text)``, level 'info', 'warn' or 'error' (the adapter's logger).
Log = Callable[[str, str], None]


def _no_log(level: str, text: str) -> None:
    """The default log: nothing."""


@dataclass(frozen=True)
class TrialInput:
    """Trial k: its signals (``t`` (N,), the others (n_joints, N): r, y, e [m], u_fb,
    u_ff [A or N], ...), joint names, phase (``array_codec.PHASE_*``) and, when the
    controller (the source) marked it invalid, why ('' = valid).
    """

    trial: int
    signals: Mapping[str, Any]
    joint_names: tuple[str, ...]
    phase: int = PHASE_ILC
    invalid: str = ''
    hold: Any = None


@dataclass(frozen=True)
class Outcome:
    """What :meth:`Learner.learn` did with trial ``trial``.

    accepted: learned and stored; then ``delta_u`` is Δu of ``next_trial`` (k + 1), to
    publish (``excitation``: the model_free excitation input). Refused: ``reason``
    says why, ``next_trial`` is still k and ``delta_u`` the Δu_k to keep publishing.
    ``event``: the status event ('' = unchanged); ``peaks_m``: max|e| per joint [m].
    """

    accepted: bool
    trial: int
    next_trial: int
    delta_u: np.ndarray
    reason: str = ''
    event: str = ''
    excitation: bool = False
    peaks_m: tuple[float, ...] = ()
    level: str = 'error'


class Learner:
    """The learner of ``config`` (module docstring); ``store``: the trial store (None =
    none); ``default_model(law, dt)``: the design model when ``model_file`` is '';
    ``unfreeze_service``: the name the log gives for unfreezing.
    """

    def __init__(self, config: LearnerConfig, store: TrialStore | None = None,
                 log: Log = _no_log,
                 default_model: Callable[[str, float], Any] | None = None,
                 unfreeze_service: str = '~/unfreeze') -> None:
        self.config, self.store, self._log = config, store, log
        self.unfreeze_service = unfreeze_service
        self._default_model = default_model
        self.laws: JointLaws | CoupledLaw | None = None
        self.n, self.dt = 0, 0.0
        self.expected: int | None = None       # the trial learned next
        self.delta_u = np.empty((len(config.joints), 0))   # Δu of ``expected``
        self.guard = DivergenceGuard(config.guard)
        self.peaks: dict[int, list[float]] = {}   # max|e| per joint of learned trials
        self.excitation_of: tuple[int, np.ndarray, dict[str, np.ndarray]] | None = None

    # ------------------------------------------------------------ start / resume
    def make_laws(self, dt: float) -> JointLaws | CoupledLaw:
        """The law over the joints for trials at ``dt`` [s] (``joint_laws.joint_laws``:
        one per joint, or one MIMO law over all; ValueError).
        """
        c = self.config
        model = None
        if c.model_file:
            model = model_from_file(c.law, c.model_file, dt)
        elif c.law in MODEL_LAWS:
            if self._default_model is None:
                raise ValueError(f'law {c.law} needs a design model: give a model file')
            model = self._default_model(c.law, dt)
        return joint_laws(c.law, c.settings, c.joints, model, dt, c.current_limit)

    def start(self, n: int, dt: float, delta_u: np.ndarray | None = None) -> Outcome:
        """Learn trials of ``n`` samples at ``dt`` [s]: the first Feedforward (trial 0
        with ``delta_u`` or zeros; resumed: trial j + 1 with the stored Δu). ValueError
        for settings that do not fit dt or a store that does not fit the reference.
        """
        self.laws = self.make_laws(dt)
        self.n, self.dt = int(n), float(dt)
        nj = len(self.config.joints)
        k, du = 0, np.zeros((nj, self.n)) if delta_u is None else np.array(delta_u, float)
        excitation = False
        store = self.store
        latest = store.latest() if store is not None else None
        if store is not None and latest is not None and not self.config.resume:
            self._log('warn', f'{store.directory} holds trials up to {latest[0]}, resume '
                      'is false: starting at trial 0 (they are overwritten)')
            store.clear_unfreeze_requests()
        elif store is not None and latest is not None:
            j, stored = latest
            if stored.shape == (self.n,) and nj == 1:
                stored = stored.reshape(1, self.n)    # a store of the one-joint learner
            if stored.shape != (nj, self.n):
                raise ValueError(f'{store.directory}: stored Δu_{j + 1} has shape '
                                 f'{stored.shape}, the reference has {self.n} samples of '
                                 f'joints {list(self.config.joints)}; use another storage_dir '
                                 'or resume:=false')
            k, du = j + 1, stored
            self._log('info', f'resumed from {store.directory}: trials 0..{j} stored')
            if self.config.enabled:
                replay_guard(self, j)
                excitation = rearm_excitation(self, j, stored)
        if not self.config.enabled:
            du = np.zeros((nj, self.n))
        self._expect(k, du)
        return Outcome(True, k - 1, k, self.delta_u, event='', excitation=excitation)

    def _expect(self, k: int, delta_u: np.ndarray) -> None:
        self.expected, self.delta_u = k, np.array(delta_u, dtype=np.float64)

    # ------------------------------------------------------------ learning
    def _refusal(self, t: TrialInput) -> Outcome | None:
        """The outcome of a trial refused before any learning, None to learn it."""
        k = t.trial

        def no(reason: str, event: str = '', level: str = 'error') -> Outcome:
            return Outcome(False, k, k if self.expected is None else self.expected,
                           self.delta_u, f'trial data {k} rejected: {reason}', event,
                           level=level)
        if self.expected is None:
            return no('it came before the reference: ignored')
        if k < self.expected:
            return no(f'trial {k} already learned: ignored', level='info')
        if k > self.expected:
            return no(f'expected trial {self.expected}')
        keep = f'not learned, not stored; Δu_{k} stays published and trial {k} is expected again'
        if t.invalid:
            return no(f'the controller marked it invalid ({t.invalid}): {keep}',
                      f'rejected_invalid_trial_{k}')
        if tuple(t.joint_names) != self.config.joints:
            return no(f"its joint_names {list(t.joint_names)} are not the learner's "
                      f'joint_names {list(self.config.joints)}: not learned, not stored')
        wrong = [f'{name} has {np.shape(v)[-1]}' for name, v in t.signals.items()
                 if np.shape(v)[-1] != self.n]
        if wrong:
            return no(f'{", ".join(wrong)} samples, the reference has {self.n}')
        bad = [name for name, v in t.signals.items() if not np.all(np.isfinite(v))]
        if bad:
            return no(f'non-finite values in {", ".join(bad)}: not learned, not stored',
                      f'rejected_nonfinite_trial_{k}')
        return None

    def _held(self, hold: Any) -> np.ndarray | None:
        """The samples whose Δu is kept (N,): ``hold`` widened by the laws' lead
        (Δu[n] learns from s[n + λ] and s[n + λ − 1]), None for none.
        """
        if hold is None:
            return None
        h = np.asarray(hold, dtype=bool).ravel()
        if h.shape != (self.n,) or not h.any():
            return None
        lead = max(int(getattr(st, 'lead_samples', 1)) for st in self.config.settings)
        idx = np.flatnonzero(h)
        out = np.zeros(self.n, dtype=bool)
        for shift in range(-lead - 1, 2):
            out[np.clip(idx + shift, 0, self.n - 1)] = True
        return out

    def _base(self, k: int, trial: Mapping[str, np.ndarray], phase: int) -> np.ndarray:
        """The feed-forward trial k applied: its u_ff (else the Δu_k published)."""
        if 'u_ff' not in trial:
            return self.delta_u
        base = np.array(trial['u_ff'], dtype=np.float64)
        if phase == PHASE_LFFC:
            self._log('info', f'ILC initialised from the LFFC feed-forward of trial {k} (max '
                      f'|u_ff| {float(np.max(np.abs(base), initial=0.0)):.3e}; the published '
                      f'Δu_{k} was not applied)')
        elif not np.allclose(base, self.delta_u, rtol=0.0, atol=1e-12):
            diff = float(np.max(np.abs(base - self.delta_u)))
            self._log('warn', f'trial {k}: the u_ff the controller applied differs from the '
                      f'Δu_{k} published (max diff {diff:.3e}); learning from the applied u_ff')
        return base

    def learn(self, t: TrialInput) -> Outcome:
        """Learn trial ``t.trial`` (module docstring): Δu_{k+1} or the refusal."""
        refused = self._refusal(t)
        if refused is not None:
            return refused
        k = t.trial
        trial = {name: np.asarray(v, dtype=np.float64) for name, v in t.signals.items()}
        base = self._base(k, trial, t.phase)
        held = self._held(t.hold)
        e = trial.get('e')
        if e is not None and held is not None and not held.all():
            e = np.atleast_2d(e)[:, ~held]
        peaks = tuple(np.max(np.abs(np.atleast_2d(e)), axis=1).tolist()) if e is not None else ()
        peak = max(peaks) if peaks else None
        excitation = False
        if not self.config.enabled:
            next_du, event = np.zeros((len(self.config.joints), self.n)), f'stored_trial_{k}'
        elif t.phase == PHASE_EXCITATION:
            got = self._learn_excitation(k, trial)
            if isinstance(got, str):
                return Outcome(False, k, k, self.delta_u, got)
            next_du, event = got
        else:
            try:
                next_du, event, excitation = self._learn_ilc(k, base, trial, peak)
            except ValueError as exc:
                return Outcome(False, k, k, self.delta_u, f'trial data {k} rejected: {exc}')
            if held is not None and event and not excitation:
                next_du = np.where(held, base, next_du)
        if peaks:
            self.peaks[k] = list(peaks)
            for old in [j for j in self.peaks if j < k - 1 and j != self.guard.best_trial]:
                del self.peaks[old]
        if self.store is not None:
            self.store.save(k, trial, next_du, t.phase)
        self._expect(k + 1, next_du)
        return Outcome(True, k, k + 1, self.delta_u, '', event, excitation, peaks, 'info')

    def _learn_ilc(self, k: int, base: np.ndarray, trial: dict[str, np.ndarray],
                   peak: float | None) -> tuple[np.ndarray, str, bool]:
        """(Δu_{k+1}, event, excitation) after a PD / LFFC / ILC trial; the law's
        ValueError passes (the trial must not enter the guard's history).
        """
        assert self.laws is not None
        guard, model_free = self.guard, self.laws.needs_excitation
        was_frozen = guard.frozen
        # update first (also while frozen: the guard may unfreeze on this trial)
        candidate = (self.laws.excitation_input(base, trial) if model_free
                     else self.laws.update(base, trial))
        self.excitation_of = None
        decision = guard.observe(k, peak, base) if peak is not None else None
        if decision is not None and decision.frozen:
            if decision.tripped_now:
                self._log('warn', f'DIVERGENCE: {decision.reason}. Learning STOPPED: '
                          f'publishing the best Δu so far (from trial {decision.best_trial}, '
                          f'max|e| {decision.best_max_abs_error_m:.3e} m) tagged {k + 1} and '
                          f'for every further trial; {self.way_out()}')
                return decision.best_delta_u, f'diverged_at_trial_{k}', False
            if was_frozen:
                self._log('warn', f'trial {k}: learning frozen ({guard.reason}); Δu_{k + 1} = '
                          f'the best Δu (trial {decision.best_trial}); {self.way_out()}')
            return decision.best_delta_u, '', False
        event = f'learned_trial_{k}'
        if model_free:
            self.excitation_of = (k, np.array(base, dtype=np.float64),
                                  {n: np.array(v) for n, v in trial.items()})
        if decision is not None and decision.unfrozen_now:
            event = f'unfrozen_after_trial_{k}'
            self._log('warn', f'learning UNFROZEN after trial {k}: {decision.good_run} good '
                      f'trials at the best Δu (trial {decision.best_trial}, max|e| '
                      f'{decision.best_max_abs_error_m:.3e} m); learning goes on from it '
                      f'(automatic unfreeze {guard.auto_unfreezes} of '
                      f'{guard.settings.max_unfreezes})')
        return candidate, event, model_free

    def _learn_excitation(self, k: int, trial: dict[str, np.ndarray]
                          ) -> tuple[np.ndarray, str] | str:
        """(Δu_{k+1}, event) after the EXCITATION trial k: the model_free update of trial
        k − 1 with this trial's data; without a pending excitation of trial k − 1 the
        Δu_k applied is kept. A str: the refusal.
        """
        assert self.laws is not None
        pending, self.excitation_of = self.excitation_of, None
        if pending is None or pending[0] != k - 1:
            self._log('warn', f'trial {k} is an excitation trial but no excitation input of '
                      f'trial {k - 1} was published (law {self.config.law}'
                      + (', learning frozen' if self.guard.frozen else '')
                      + f'): not learned from; Δu_{k + 1} = the Δu_{k} applied')
            return np.array(self.delta_u, dtype=np.float64), f'excitation_trial_{k}_unused'
        _, base, trial_k = pending
        try:
            self.laws.set_excitation(trial)
            next_du = self.laws.update(base, trial_k)
        except ValueError as exc:
            self.excitation_of = pending      # trial k may come again
            return f'trial data {k} (excitation) rejected: {exc}'
        return next_du, f'learned_excitation_trial_{k}'

    # ------------------------------------------------------------ guard, status
    def way_out(self) -> str:
        """How a frozen guard gets unfrozen (for the log)."""
        g = self.guard
        auto = (f'it unfreezes after {g.settings.unfreeze_after_trials} good trials at it '
                f'({g.good_run} so far)' if g.auto_unfreeze_left
                else 'no automatic unfreeze left')
        return (f'{auto}, or call {self.unfreeze_service}; fix the learning gains / lead / '
                'Q-filter if it diverges again')

    def unfreeze(self) -> tuple[bool, str]:
        """Unfreeze before the expected trial (recorded in the store): (done, message)."""
        k = self.expected
        if not self.config.enabled or k is None or not self.guard.frozen:
            return False, ('learning is disabled (enabled: false)' if not self.config.enabled
                           else f'not frozen: learning goes on (next trial {k})')
        reason, best = self.guard.reason, self.guard.best_trial
        if self.store is not None:
            try:
                self.store.record_unfreeze_request(k)
            except (OSError, ValueError) as exc:
                return False, f'not unfrozen: could not record the request: {exc}'
        self.guard.unfreeze(k)
        return True, (f'unfrozen before trial {k} (was frozen: {reason}); trial {k} runs with '
                      f'the best Δu (trial {best}) and is learned from')

    @property
    def learning_state(self) -> int:
        """LEARNING / FROZEN / DISABLED (ilc_interfaces/Feedforward)."""
        if not self.config.enabled:
            return DISABLED
        return FROZEN if self.guard.frozen else LEARNING

    def status(self) -> dict[str, Any]:
        """The LearnerStatus fields but ``event`` (NaN = none yet)."""
        g, nj = self.guard, len(self.config.joints)
        none = [math.nan] * nj   # never an empty float64[]: rosbags cannot decode it
        return dict(
            learning_state=self.learning_state,
            next_trial=0 if self.expected is None else self.expected,
            best_trial=-1 if g.best_trial is None else g.best_trial,
            best_max_abs_error_m=(math.nan if g.best_trial is None
                                  else float(g.best_max_abs_error_m)),
            last_max_abs_error_m=float(g.history[-1][1]) if g.history else math.nan,
            frozen_at_trial=g.tripped_at if g.frozen and g.tripped_at is not None else -1,
            law=self.config.law,
            current_limit_active_samples=int(self.laws.limited_samples if self.laws else 0),
            joint_names=list(self.config.joints),
            best_max_abs_error_per_joint_m=(self.peaks.get(g.best_trial, none)
                                            if g.best_trial is not None else none),
            last_max_abs_error_per_joint_m=(self.peaks.get(g.history[-1][0], none)
                                            if g.history else none))
