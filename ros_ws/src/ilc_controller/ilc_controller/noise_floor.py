"""Predicted noise floor of a learning law: the stationary RMS of the measured error
caused by learning the measurement noise (pure numpy, no rclpy).

Model (long trial, stationary, per frequency ω of the trial's DFT grid): the measured
error of trial k is e_k = d − P_t Δu_k − n_k with white noise n_k of standard deviation
σ [m], independent between trials and samples, P_t the true closed loop Δu → y. A law
that is linear per frequency updates

    Δu_k+1 = λ(ω) Δu_k + K(ω) e_k + c   ⇒   Δu_k+1 = λ Δu_k − K n_k + const,

λ = λ0 − K P_t (λ0: λ with P_t = 0). The stationary learned part ũ of Δu (zero mean)
then has the spectrum S_u = σ² |K|² / (1 − |λ|²), and since ũ_k depends only on the
noises of earlier trials, n_k is independent of it:

    S_e(ω) = σ² (1 + |X|² / (1 − |λ|²)),   X = K P_t = λ0 − λ,

the mean of S_e over the DFT grid the stationary mean square (deterministic error
excluded). After k updates from a Δu that holds no noise, the geometric sum is
partial: |X|² (1 − |λ|^2k) / (1 − |λ|²) (``iterations``; slow frequencies, |λ| near
1, take about 1/(1 − |λ|²) iterations to reach their share). A fixed scalar gain γ
(λ = 1 − γ, X = γ) gives σ²·2/(2 − γ): a full step (γ = 1) the RMS √2 σ. Per law
(λ from ``law_convergence.law_frequency_gain``, X = λ0 − λ, except pd_type):

- norm_optimal: X = G q P̄_d P_t / (q |P_d|² + s + r), with the noise shrinkage at its
  stationary gain G = noise_min_gain (``laws.noise_gain``: at the noise floor the
  error is noise at every frequency, G = g_min there; 1 without shrinkage);
- gradient: X = β P̄_d P_t;  inverse: X = |H_Q|² γ P̂⁻¹ P_t;
- pd_type: Δu_k+1 = Q(Δu_k + L s_k), s the learning signal: 'error' X = |H_Q|² L P_t;
  'feedback' (s = u_fb = Kp e + Kd ė, the velocity measured without noise, ė the
  backward difference of the model's error) λ = |H_Q|²(1 − L C P_t), the noise
  reaching s as Kp n: X_n = |H_Q|² L Kp P_t in place of X;
- model_free: not predicted: its gradient is measured in an extra excitation trial,
  whose own noise enters the estimate scaled by ‖e_k‖∞ / a (a gain that depends on
  the error level, not a fixed linear map), and it has no design model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .law_convergence import law_frequency_gain
from .learning_circles import learning_operator_response, q_filter_gain

__all__ = ['NoiseFloor', 'predict_noise_floor', 'noise_floor_spectrum']


@dataclass(frozen=True)
class NoiseFloor:
    """law: its name; sigma_m: σ [m]; rms_m: predicted stationary RMS of e [m];
    ratio: rms_m / σ (1 = no noise learned; √2 = learned at full gain).
    """

    law: str
    sigma_m: float
    rms_m: float
    ratio: float


class _ZeroModel:
    """P_t = 0: ``law_frequency_gain`` then gives λ0."""

    @staticmethod
    def frequency_response(freqs_hz: np.ndarray) -> np.ndarray:
        return np.zeros(np.asarray(freqs_hz).shape, complex)


def _pd_type(law: Any, p_t: np.ndarray, f: np.ndarray, dt: float,
             pd_gains: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray]:
    s = law.settings
    qg = q_filter_gain(s, f, dt)
    lop = learning_operator_response(s, f, dt)
    if s.learning_signal == 'error':
        x = qg * lop * p_t
        return qg - x, x
    if pd_gains is None:
        raise ValueError('pd_type learning from the feedback needs pd_gains=(Kp [A/m], '
                         'Kd [A·s/m]) (the noise reaches u_fb through Kp)')
    kp, kd = pd_gains
    z = np.exp(2j * np.pi * f * dt)
    c = kp + kd * (1.0 - 1.0 / z) / dt
    return qg * (1.0 - lop * c * p_t), qg * lop * kp * p_t


def noise_floor_spectrum(law: Any, design_model: Any, n_samples: int,
                         true_model: Any = None,
                         pd_gains: tuple[float, float] | None = None,
                         iterations: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(freqs [Hz] of the N-sample DFT grid to Nyquist, S_e/σ² at each): the measured
    error's power density over the noise's, stationary, or in trial ``iterations``
    (k >= 0 updates after a noise-free Δu; module docstring).
    """
    name = getattr(law, 'name', type(law).__name__)
    if getattr(law, 'needs_excitation', False):
        raise ValueError(f'{name}: the noise floor of a model-free law is not predicted (its '
                         'excitation trial adds noise scaled by the error level; no design model)')
    n = int(n_samples)
    if n < 2:
        raise ValueError(f'n_samples must be >= 2, got {n_samples!r}')
    if getattr(design_model, 'ltv', True):
        raise ValueError(f'{name}: the noise floor needs an LTI design model')
    dt = design_model.dt
    true = design_model if true_model is None else true_model
    true.check_dt(dt)
    f = np.fft.rfftfreq(n, dt)
    if name == 'pd_type':
        lam, x = _pd_type(law, true.frequency_response(f), f, dt, pd_gains)
    else:
        lam0 = law_frequency_gain(law, _ZeroModel(), f)
        lam = law_frequency_gain(law, true, f)
        x = lam0 - lam
        if name == 'norm_optimal':
            g = law.settings.noise_min_gain
            x = g * x
            lam = lam0 - x
    denom = 1.0 - np.abs(lam) ** 2
    learned = np.abs(x) ** 2
    if np.any((denom <= 0.0) & (learned > 0.0)):
        bad = f[(denom <= 0.0) & (learned > 0.0)]
        raise ValueError(f'{name}: |λ| >= 1 at {bad[0]:.4g} Hz: the learned noise grows '
                         'without bound (the iteration does not converge there)')
    if iterations is not None:
        if int(iterations) != iterations or iterations < 0:
            raise ValueError(f'iterations must be an integer >= 0, got {iterations!r}')
        learned = learned * (1.0 - np.abs(lam) ** (2 * int(iterations)))
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(learned > 0.0, learned / denom, 0.0)
    return f, 1.0 + ratio


def predict_noise_floor(law: Any, design_model: Any, sigma_m: float, n_samples: int,
                        true_model: Any = None,
                        pd_gains: tuple[float, float] | None = None,
                        iterations: int | None = None) -> NoiseFloor:
    """Stationary RMS [m] of e = r − y_meas caused by learning white measurement noise σ
    [m] with ``law`` (from ``laws.make_law``) on an N-sample trial; ``design_model`` the
    law's LTI ``DesignModel`` (pd_type has none: the loop it learns on), ``true_model``
    the plant's (default: the design model), ``pd_gains`` (Kp [A/m], Kd [A·s/m]) for
    pd_type learning from the feedback; ``iterations`` k: in trial k instead of
    stationary (k updates after a noise-free Δu).
    """
    sigma = float(sigma_m)
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise ValueError(f'sigma_m must be finite and >= 0 m, got {sigma_m!r}')
    f, s_e = noise_floor_spectrum(law, design_model, n_samples, true_model, pd_gains,
                                  iterations)
    n = int(n_samples)
    weight = np.full(f.size, 2.0)            # the rfft bins stand for ±f
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    ratio = math.sqrt(float(np.sum(weight * s_e)) / n)
    return NoiseFloor(law=getattr(law, 'name', type(law).__name__), sigma_m=sigma,
                      rms_m=ratio * sigma, ratio=ratio)
