"""Gradient (adjoint) ILC: Δu_{k+1} = Δu_k + β Pᵀ e_k.

Pᵀ is the design model run backwards in time (``DesignModel.adjoint``, O(N)). For
the exact model e_{k+1} = (I − β P Pᵀ) e_k, so the error norm falls monotonically
when 0 < β < 2/‖P‖²; β = step_fraction · 2/σ² with σ the larger of the H∞ norm
(LTI; an upper bound of ‖P‖ on any horizon) and the power-iteration estimate of
the largest singular value on the trial (O(N) per iteration), times 1.001.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ilc_model.design_model import FixedModel
from .base import ModelBasedLaw, check_number, trial_signal

__all__ = ['GradientSettings', 'GradientILC']


@dataclass(frozen=True)
class GradientSettings:
    """Attributes
    ----------
    step_fraction : β as a fraction of the monotonic bound 2/‖P‖², in (0, 1).
    power_iterations : power iterations for ‖P‖ on the trial (>= 1).
    """

    step_fraction: float = 0.5
    power_iterations: int = 30

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'step_fraction', self.step_fraction, 0.0, False, 1.0, False)
        it = self.power_iterations
        if isinstance(it, bool) or not isinstance(it, (int, np.integer)) or it < 1:
            raise ValueError(f'{owner}.power_iterations must be an integer >= 1, got {it!r}')


class GradientILC(ModelBasedLaw):
    """Adjoint learner on the error e = r − y."""

    name = 'gradient'

    def __init__(self, settings: GradientSettings, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(settings, model, dt, current_limit_a)
        self._norm_cache: dict[tuple[int, int], float] = {}
        self.beta = math.nan   # β of the last update [A²/m² per sample]

    def operator_norm(self, model: Any, n: int) -> float:
        """σ ≥ ‖P‖ estimate [m/A] used for β (cached for a fixed model)."""
        key = (id(model), n)
        if key in self._norm_cache:
            return self._norm_cache[key]
        sigma = model.operator_norm(n, self.settings.power_iterations)
        if not model.ltv:
            sigma = max(sigma, model.hinf_norm())
        sigma *= 1.001
        if isinstance(self.source, FixedModel):
            self._norm_cache[key] = sigma
        return sigma

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        model = self.source.model_for(trial, du.size)
        sigma = self.operator_norm(model, du.size)
        if sigma == 0.0:
            raise ValueError(f'{model.name}: the model has zero gain (P = 0): nothing to learn')
        self.beta = self.settings.step_fraction * 2.0 / sigma ** 2
        return self._project(du + self.beta * model.adjoint(e))
