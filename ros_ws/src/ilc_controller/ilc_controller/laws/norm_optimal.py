"""Norm-optimal ILC (Amann, Owens and Rogers), O(N) by the Riccati two-pass form.

Δu_{k+1} = Δu_k + δ*, δ* = argmin ‖e_{k+1}‖²_Q + ‖δ‖²_S + ‖Δu_k + δ‖²_R with the
predicted error e_{k+1} = e_k − P δ of the design model P (closed loop: plant + PD,
Δu [A] → y [m]); scalar weights per sample. Solved by ``riccati.norm_optimal_step``
(never an N × N matrix). For the exact model (and R = 0) the error norm falls at
every iteration: ‖e_{k+1}‖ <= ‖e_k‖, since δ = 0 is admissible and the cost is
strictly convex.

Measurement noise: by default, once the error is within ``noise_onset`` times the
noise, the step learns from the error after the noise shrinkage of ``noise_gain``
(per frequency G = 1 where the error stands above the noise, down to
``noise_min_gain`` where it is noise), so the noise is not learned into Δu at full
gain; the noise is estimated from what did not repeat between two consecutive
trials, and a noise-free error is learned as before (G = 1).

The model comes from a ``ModelSource``: a fixed LTI/LTV model, or the plant's
friction linearised along the last trial's measured velocity (rebuilt every trial).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .base import ModelBasedLaw, check_number, trial_signal
from .noise_gain import NoiseShrinkage
from .riccati import StationaryRiccati, norm_optimal_step

__all__ = ['NormOptimalSettings', 'NormOptimalILC']


@dataclass(frozen=True)
class NormOptimalSettings:
    """Weights of the norm-optimal cost (per sample).

    Attributes
    ----------
    error_weight : Q [1/m²], > 0, on the predicted error e_{k+1}.
    change_weight : S [1/A²], > 0, on the change Δu_{k+1} − Δu_k (the larger S/Q,
        the slower and more robust the learning).
    input_weight : R [1/A²], >= 0, on Δu_{k+1} itself (R > 0 leaves a floor).
    noise_min_gain : smallest gain g_min of the noise shrinkage (dimensionless), in
        (0, 1]: the share of the noise learned once the error is at the noise level
        (stationary RMS error ≈ σ·√(2/(2 − g_min)) for an exact model); 1 = no
        shrinkage (every step at full gain).
    noise_band : lower edge of the band where the trial-to-trial change of the error
        is taken as measurement noise, as a fraction of the Nyquist frequency, in (0, 1).
    noise_onset : the shrinkage acts once RMS(e) <= noise_onset × the estimated noise
        σ̂ (dimensionless, >= 1); above, every step is at full gain.
    """

    error_weight: float = 1e10
    change_weight: float = 1.0
    input_weight: float = 0.0
    noise_min_gain: float = 0.1
    noise_band: float = 0.9
    noise_onset: float = 30.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'error_weight', self.error_weight, 0.0, low_inclusive=False)
        check_number(owner, 'change_weight', self.change_weight, 0.0, low_inclusive=False)
        check_number(owner, 'input_weight', self.input_weight, 0.0)
        check_number(owner, 'noise_min_gain', self.noise_min_gain, 0.0, False, 1.0)
        check_number(owner, 'noise_band', self.noise_band, 0.0, False, 1.0, False)
        check_number(owner, 'noise_onset', self.noise_onset, 1.0)


class NormOptimalILC(ModelBasedLaw):
    """Norm-optimal learner on the error e = r − y; ``update(delta_u, trial)``;
    ``noise`` the shrinkage (its ``noise_std_m`` and ``mean_gain`` of the last update).
    """

    name = 'norm_optimal'

    def __init__(self, settings: NormOptimalSettings, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(settings, model, dt, current_limit_a)
        self._stationary: StationaryRiccati | None = None
        self.noise = NoiseShrinkage(settings.noise_band, settings.noise_min_gain,
                                    settings.noise_onset, self.dt)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        model = self.source.model_for(trial, du.size)
        s = self.settings
        stationary = None
        if not model.ltv:
            if self._stationary is None:
                self._stationary = StationaryRiccati(model, s.error_weight, s.change_weight,
                                                     s.input_weight)
            stationary = self._stationary
        learned = self.noise.shrink(du, e)
        delta = norm_optimal_step(model, learned, du, s.error_weight, s.change_weight,
                                  s.input_weight, stationary)
        out = self._project(du + delta)
        if self.noise.active:
            self.noise.expect(out, e - model.forward(out - du))
        return out
