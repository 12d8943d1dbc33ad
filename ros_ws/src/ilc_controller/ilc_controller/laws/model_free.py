"""Model-free ILC by the time-reversal gradient estimate.

The gradient law needs Pᵀ e_k. For an LTI loop Pᵀ = R P R (R: time reversal), so
it can be measured: run an extra *excitation* trial with the feed-forward
Δu_k + a·R e_k/‖e_k‖∞ (a [A] the excitation amplitude), then

    P (R e_k) ≈ (e_k − e_exc)·‖e_k‖∞ / a,   Pᵀ e_k ≈ R P R e_k,

and Δu_{k+1} = Δu_k + β Pᵀ e_k with a user step β [A²/m²] (no model, so no
model-based bound: β < 2/‖P‖²; for the default loop ‖P‖ ≈ 1/Kp = 4.8e-3 m/A, so
β < 8.6e4). The plant's nonlinearity and noise enter the estimate; that is the
price of needing no model.

Protocol (for the orchestrator): after trial k, ``excitation_input(delta_u, trial)``
gives the feed-forward of the extra trial; run it, pass its data to
``set_excitation(trial_exc)``, then ``update(delta_u, trial)``. ``update`` without
a matching excitation raises ValueError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .base import LearningLaw, check_number, trial_signal

__all__ = ['ModelFreeSettings', 'ModelFreeILC']


@dataclass(frozen=True)
class ModelFreeSettings:
    """Attributes
    ----------
    step_size : β [A²/m²], > 0.
    excitation_a : amplitude a of the time-reversed error in the excitation trial [A], > 0.
    """

    step_size: float = 2e4
    excitation_a: float = 0.05

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'step_size', self.step_size, 0.0, low_inclusive=False)
        check_number(owner, 'excitation_a', self.excitation_a, 0.0, low_inclusive=False)


class ModelFreeILC(LearningLaw):
    """Time-reversal gradient learner (module docstring)."""

    name = 'model_free'
    needs_excitation = True

    def __init__(self, settings: ModelFreeSettings, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(dt, current_limit_a)
        self.settings = settings
        self._pending: tuple[np.ndarray, float, np.ndarray] | None = None  # (e_k, scale, Δu_k)
        self._response: np.ndarray | None = None

    def excitation_input(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Feed-forward [A] of the excitation trial after trial k (not projected: the
        plant's own current limit applies).
        """
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        peak = float(np.max(np.abs(e)))
        scale = self.settings.excitation_a / peak if peak > 0.0 else 0.0
        self._pending = (e.copy(), scale, du.copy())
        self._response = None
        return du + scale * e[::-1]

    def set_excitation(self, trial_exc: Mapping[str, np.ndarray]) -> None:
        """Data of the excitation trial run with ``excitation_input``'s feed-forward."""
        if self._pending is None:
            raise ValueError('excitation trial data without a pending excitation_input')
        e_k, scale, _ = self._pending
        e_exc = trial_signal(trial_exc, 'e', e_k.size, self.name)
        # P (scale·R e_k) = e_k − e_exc
        self._response = np.zeros_like(e_k) if scale == 0.0 else (e_k - e_exc) / scale

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        if self._pending is None or self._response is None:
            raise ValueError('model_free: run the excitation trial first (excitation_input, '
                             'then set_excitation with its data)')
        e_k, _, du_k = self._pending
        if not (np.array_equal(e_k, e) and np.array_equal(du_k, du)):
            raise ValueError('model_free: the excitation belongs to another trial or Δu')
        grad = self._response[::-1]          # ≈ Pᵀ e_k
        self._pending = self._response = None
        return self._project(du + self.settings.step_size * grad)
