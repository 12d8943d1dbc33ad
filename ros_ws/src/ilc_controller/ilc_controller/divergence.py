"""Divergence guard of the learner (pure numpy, no rclpy).

The learner hands the guard, after every learned trial k, the peak tracking error
max|e_k| and the feed-forward Δu_k that trial used. The guard keeps the trial with
the smallest peak error (the *best* trial and its Δu) and **trips** when

- ``patience`` > 0 and the peak error grew in ``patience`` consecutive trials,
  ``max|e_k| > (1 + tolerance)·max|e_{k−1}|`` (the sampled learning law failing at
  high frequencies grows slowly for many trials before it blows up), or
- the peak error exceeds the bound: ``bound_m`` when > 0, else ``bound_factor`` ×
  the peak error of the first observed trial (trial 0, PD only) when
  ``bound_factor`` > 0, or
- the peak error is not finite.

Once tripped the guard is **frozen**: the learner stops updating and publishes the
best Δu for every further trial. Two ways out:

- **automatically**, when ``unfreeze_after_trials`` = K > 0: after K consecutive
  *good* trials, a good trial being one run with the best Δu (the Δu it used equals
  ``best_delta_u`` within ``SAME_DELTA_U_A``) whose peak error is finite, within the
  bound and ``max|e_k| ≤ (1 + unfreeze_margin)·best max|e|``. Any other trial while
  frozen (a bad one, or one run with another Δu) resets the count to 0. Unfreezing
  resets the growth run and keeps the best trial; learning goes on from the best Δu.
  A truly divergent law would freeze and unfreeze for ever, so at most
  ``max_unfreezes`` automatic unfreezes happen in a run (a fixed cap, not a growing
  K: the cost of each retry, ``patience`` growing trials, is bounded and known);
  after that only a request unfreezes.
- **on request**, :meth:`DivergenceGuard.unfreeze` (the learner's ``~/unfreeze``
  service): recorded as the trial index it came before; requests do not count
  towards ``max_unfreezes``.

A restarted learner rebuilds the guard by replaying the stored trials and the
recorded requests in order (:meth:`DivergenceGuard.observe` and
:meth:`DivergenceGuard.unfreeze` make the state a pure function of that sequence;
:meth:`DivergenceGuard.replay`).

With measurement noise the peak error at the convergence floor fluctuates; three
growths in a row then happen by chance (≈ 1/8 of the windows for independent
fluctuations) and freeze learning at the best Δu found so far, which is harmless
at the floor; trials at the best Δu within ``unfreeze_margin`` of it then unfreeze
it again (using up one of ``max_unfreezes``). Raise ``tolerance`` (e.g. 0.2) or
``patience`` to avoid it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ['DivergenceSettings', 'DivergenceGuard', 'GuardDecision', 'SAME_DELTA_U_A']

#: A trial counts as run with the best Δu when max|Δu_k − best Δu| ≤ this [A]
#: (the Δu travels as float64, so in the graph the two are bit-identical).
SAME_DELTA_U_A = 1e-12


@dataclass(frozen=True)
class DivergenceSettings:
    """When the guard trips (see the module docstring).

    Attributes
    ----------
    patience : consecutive growing trials that trip the guard; 0 = never by growth.
    bound_m : absolute bound on max|e| [m]; 0 = use ``bound_factor``.
    bound_factor : relative bound, × max|e| of the first observed trial; 0 = none
        (only used when ``bound_m`` is 0).
    tolerance : relative growth that counts: max|e_k| > (1 + tolerance)·max|e_{k−1}|.
    unfreeze_after_trials : K, consecutive good trials at the best Δu that unfreeze a
        frozen guard; 0 = never automatically. Default 3, the same evidence as
        ``patience`` asks for a trip: one poisoned trial then costs K trials at the
        best Δu, not the rest of the run (a run that never freezes, like the default
        experiment, is unaffected).
    unfreeze_margin : a good trial has max|e| ≤ (1 + margin)·best max|e|. Default 0.5:
        a repeated trial at the same Δu gives the same peak error in the simulator,
        and one within tens of percent with measurement noise at the floor, while a
        poisoned or diverging trial is off by orders of magnitude.
    max_unfreezes : automatic unfreezes allowed in a run (0 = none); default 3.
    """

    patience: int = 3
    bound_m: float = 0.0
    bound_factor: float = 10.0
    tolerance: float = 0.0
    unfreeze_after_trials: int = 3
    unfreeze_margin: float = 0.5
    max_unfreezes: int = 3

    def __post_init__(self) -> None:
        for name in ('patience', 'unfreeze_after_trials', 'max_unfreezes'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    or value < 0:
                raise ValueError(f'DivergenceSettings.{name} must be an integer >= 0, '
                                 f'got {value!r}')
        for name in ('bound_m', 'bound_factor', 'tolerance', 'unfreeze_margin'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ValueError(f'DivergenceSettings.{name} must be finite and >= 0, '
                                 f'got {value!r}')


@dataclass(frozen=True)
class GuardDecision:
    """The guard's verdict after one observation.

    ``frozen``: learning is stopped (use ``best_delta_u`` as Δu_{k+1});
    ``tripped_now``: this observation tripped the guard (log it loudly);
    ``reason``: why it tripped ('' while learning); ``growth_run``: current run of
    consecutive growths; ``unfrozen_now``: this observation was the K-th good trial
    and unfroze the guard (learn from it, from the best Δu); ``good_run``: current run
    of good trials while frozen.
    """

    frozen: bool
    tripped_now: bool
    reason: str
    best_trial: int
    best_max_abs_error_m: float
    best_delta_u: np.ndarray
    growth_run: int
    unfrozen_now: bool = False
    good_run: int = 0


@dataclass
class DivergenceGuard:
    """Tracks max|e| per trial and the best Δu; trips on divergence, unfreezes after
    K good trials at the best Δu or on request.
    """

    settings: DivergenceSettings = field(default_factory=DivergenceSettings)
    history: list[tuple[int, float]] = field(default_factory=list)
    frozen: bool = False
    reason: str = ''
    tripped_at: int | None = None
    best_trial: int | None = None
    best_max_abs_error_m: float = math.inf
    best_delta_u: np.ndarray | None = None
    growth_run: int = 0
    #: Good trials in a row while frozen.
    good_run: int = 0
    #: Automatic unfreezes so far (compared with ``settings.max_unfreezes``).
    auto_unfreezes: int = 0
    #: Trial index each granted request came before, in order.
    requests: list[int] = field(default_factory=list)

    @classmethod
    def replay(cls, settings: DivergenceSettings,
               observations: list[tuple[int, float, np.ndarray]],
               requests: Sequence[int] = ()) -> 'DivergenceGuard':
        """The guard after ``observations`` (k, max|e| [m], Δu_k [A]) in order, with
        each request in ``requests`` applied before the first observation whose trial
        index is ≥ it (or after the last one).
        """
        guard = cls(settings)
        pending = sorted(int(r) for r in requests)
        for k, e, delta_u in observations:
            while pending and pending[0] <= k:
                guard.unfreeze(pending.pop(0))
            guard.observe(k, e, delta_u)
        for r in pending:
            guard.unfreeze(r)
        return guard

    @property
    def bound_m(self) -> float:
        """The active bound on max|e| [m] (inf when none, or before any trial)."""
        s = self.settings
        if s.bound_m > 0.0:
            return s.bound_m
        if s.bound_factor > 0.0 and self.history and math.isfinite(self.history[0][1]):
            return s.bound_factor * self.history[0][1]
        return math.inf

    @property
    def auto_unfreeze_left(self) -> bool:
        """True if a frozen guard may still unfreeze by itself."""
        s = self.settings
        return s.unfreeze_after_trials > 0 and self.auto_unfreezes < s.max_unfreezes

    def unfreeze(self, before_trial: int) -> bool:
        """Unfreeze on request, before trial ``before_trial`` is observed; returns False
        (and records nothing) if the guard is not frozen. Keeps the best trial.
        """
        if not self.frozen:
            return False
        self.requests.append(int(before_trial))
        self._thaw()
        return True

    def _thaw(self) -> None:
        self.frozen, self.reason, self.tripped_at = False, '', None
        self.growth_run = self.good_run = 0

    def _is_good(self, e: float, delta_u: np.ndarray) -> bool:
        best = self.best_delta_u
        d = np.asarray(delta_u, dtype=np.float64)
        return (best is not None and d.shape == best.shape
                and bool(np.all(np.abs(d - best) <= SAME_DELTA_U_A))
                and math.isfinite(e) and e <= self.bound_m
                and e <= (1.0 + self.settings.unfreeze_margin) * self.best_max_abs_error_m)

    def observe(self, k: int, max_abs_error_m: float, delta_u: np.ndarray) -> GuardDecision:
        """Record trial k (its peak error [m] and the Δu_k [A] it used) and decide."""
        e = float(max_abs_error_m)
        prev = self.history[-1][1] if self.history else None
        self.history.append((int(k), e))
        tripped_now = unfrozen_now = False
        if self.frozen:
            self.good_run = self.good_run + 1 if self._is_good(e, delta_u) else 0
            good_run = self.good_run
            if self.auto_unfreeze_left and good_run >= self.settings.unfreeze_after_trials:
                self._thaw()
                self.auto_unfreezes += 1
                unfrozen_now = True
        else:
            if math.isfinite(e) and e < self.best_max_abs_error_m:
                self.best_trial = int(k)
                self.best_max_abs_error_m = e
                self.best_delta_u = np.array(delta_u, dtype=np.float64, copy=True)
            if prev is not None and (not math.isfinite(e)
                                     or e > (1.0 + self.settings.tolerance) * prev):
                self.growth_run += 1
            else:
                self.growth_run = 0
            reason = ''
            bound = self.bound_m
            if not math.isfinite(e):
                reason = f'max|e| of trial {k} is not finite ({e!r})'
            elif e > bound:
                reason = (f'max|e| of trial {k} = {e:.3e} m exceeds the bound {bound:.3e} m')
            elif 0 < self.settings.patience <= self.growth_run:
                first = self.history[-1 - self.growth_run]
                reason = (f'max|e| grew in {self.growth_run} consecutive trials '
                          f'({first[1]:.3e} m at trial {first[0]} -> {e:.3e} m at trial {k})')
            if reason and self.best_delta_u is not None:
                self.frozen, self.reason, self.tripped_at, tripped_now = True, reason, int(k), True
                self.good_run = 0
            good_run = self.good_run
        best = self.best_delta_u if self.best_delta_u is not None else np.asarray(delta_u)
        return GuardDecision(self.frozen, tripped_now, self.reason,
                             self.best_trial if self.best_trial is not None else int(k),
                             self.best_max_abs_error_m, best, self.growth_run,
                             unfrozen_now, good_run)
