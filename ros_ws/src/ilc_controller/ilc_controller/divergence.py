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

Once tripped the guard stays tripped (frozen): the learner stops updating and
publishes the best Δu for every further trial. A restarted learner rebuilds the
guard by replaying the stored trials (:meth:`DivergenceGuard.observe` is a pure
function of the sequence of observations).

With measurement noise the peak error at the convergence floor fluctuates; three
growths in a row then happen by chance (≈ 1/8 of the windows for independent
fluctuations) and freeze learning at the best Δu found so far, which is harmless
at the floor. Raise ``tolerance`` (e.g. 0.2) or ``patience`` to avoid it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['DivergenceSettings', 'DivergenceGuard', 'GuardDecision']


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
    """

    patience: int = 3
    bound_m: float = 0.0
    bound_factor: float = 10.0
    tolerance: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.patience, bool) or not isinstance(self.patience, (int, np.integer)) \
                or self.patience < 0:
            raise ValueError(f'DivergenceSettings.patience must be an integer >= 0, '
                             f'got {self.patience!r}')
        for name in ('bound_m', 'bound_factor', 'tolerance'):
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
    consecutive growths.
    """

    frozen: bool
    tripped_now: bool
    reason: str
    best_trial: int
    best_max_abs_error_m: float
    best_delta_u: np.ndarray
    growth_run: int


@dataclass
class DivergenceGuard:
    """Tracks max|e| per trial and the best Δu; trips on divergence."""

    settings: DivergenceSettings = field(default_factory=DivergenceSettings)
    history: list[tuple[int, float]] = field(default_factory=list)
    frozen: bool = False
    reason: str = ''
    tripped_at: int | None = None
    best_trial: int | None = None
    best_max_abs_error_m: float = math.inf
    best_delta_u: np.ndarray | None = None
    growth_run: int = 0

    @property
    def bound_m(self) -> float:
        """The active bound on max|e| [m] (inf when none, or before any trial)."""
        s = self.settings
        if s.bound_m > 0.0:
            return s.bound_m
        if s.bound_factor > 0.0 and self.history and math.isfinite(self.history[0][1]):
            return s.bound_factor * self.history[0][1]
        return math.inf

    def observe(self, k: int, max_abs_error_m: float, delta_u: np.ndarray) -> GuardDecision:
        """Record trial k (its peak error [m] and the Δu_k [A] it used) and decide."""
        e = float(max_abs_error_m)
        prev = self.history[-1][1] if self.history else None
        self.history.append((int(k), e))
        tripped_now = False
        if not self.frozen:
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
        best = self.best_delta_u if self.best_delta_u is not None else np.asarray(delta_u)
        return GuardDecision(self.frozen, tripped_now, self.reason,
                             self.best_trial if self.best_trial is not None else int(k),
                             self.best_max_abs_error_m, best, self.growth_run)
