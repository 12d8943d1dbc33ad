"""Inverse-model ILC: Δu_{k+1} = Q(Δu_k + γ P̂⁻¹ e_k) with a stable approximate
inverse P̂⁻¹ of the LTI closed-loop model and the zero-phase Q-filter of ``ilc``.

P(z) = g Π(z − z_s) Π(z − z_u) / A(z): zeros z_s with |z| < ``zero_radius`` are
inverted exactly; the others (unstable, or close to the unit circle such as the
ZOH sampling zero near −1) by zero phase error tracking (Tomizuka's ZPETC):

    P̂⁻¹(z) = A(z) Π(z⁻¹ − z_u) / (g Π(z − z_s) Π(1 − z_u)²),

so P P̂⁻¹ = |Π(e^{jω} − z_u)|² / Π(1 − z_u)² is real, positive, 1 at DC: no phase
error. P̂⁻¹ is improper by deg A − #z_s samples: it is run as a causal filter
followed by a time advance of that many samples (beyond the end of the trial the
last sample is held). O(N). For the exact model with every zero inside the radius
and no Q-filter, e_{k+1} = (1 − γ) e_k apart from the last (deg A − #z_s) samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..ilc import q_filter
from ilc_model.design_model import FixedModel
from .base import LearningLaw, check_number, trial_signal

__all__ = ['InverseSettings', 'InverseILC', 'StableInverse']


@dataclass(frozen=True)
class InverseSettings:
    """Attributes
    ----------
    gain : learning gain γ (dimensionless), in (0, 2); 1 = full inverse step.
    zero_radius : zeros with |z| >= this are handled by ZPETC, in (0, 1].
    q_cutoff_hz : zero-phase Butterworth Q-filter cut-off [Hz] (0 = none; below
        Nyquist).
    q_order : Butterworth order of one Q pass (>= 1).
    """

    gain: float = 0.5
    zero_radius: float = 0.9
    q_cutoff_hz: float = 100.0
    q_order: int = 2

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'gain', self.gain, 0.0, False, 2.0, False)
        check_number(owner, 'zero_radius', self.zero_radius, 0.0, False, 1.0)
        check_number(owner, 'q_cutoff_hz', self.q_cutoff_hz, 0.0)
        o = self.q_order
        if isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 1:
            raise ValueError(f'{owner}.q_order must be an integer >= 1, got {o!r}')

    def validate(self, dt: float) -> 'InverseSettings':
        if self.q_cutoff_hz > 0.0 and self.q_cutoff_hz >= 0.5 / dt:
            raise ValueError(f'InverseSettings.q_cutoff_hz = {self.q_cutoff_hz!r} Hz must be '
                             f'below the Nyquist frequency {0.5 / dt!r} Hz')
        return self


class StableInverse:
    """P̂⁻¹ of an LTI ``DesignModel`` (module docstring); ``apply(e)`` O(N)."""

    def __init__(self, model: Any, zero_radius: float) -> None:
        if model.ltv:
            raise ValueError(f'{model.name}: the inverse law needs an LTI model')
        num, den = model.transfer_function()
        scale = float(np.max(np.abs(num))) if num.size else 0.0
        if scale == 0.0:
            raise ValueError(f'{model.name}: the model has zero gain: it cannot be inverted')
        lead = np.flatnonzero(np.abs(num) > 1e-12 * scale)
        num = num[lead[0]:]
        # drop trailing round-off coefficients (zeros at the origin of size ~1e-16)
        while num.size > 1 and abs(num[-1]) <= 1e-12 * scale:
            num = num[:-1]
        den = den / den[0]
        g = float(num[0])
        zeros = np.roots(num) if num.size > 1 else np.zeros(0)
        stable = np.abs(zeros) < zero_radius
        self.zeros_exact, self.zeros_zpetc = zeros[stable], zeros[~stable]
        poly_s = np.real(np.poly(self.zeros_exact)) if self.zeros_exact.size else np.ones(1)
        poly_u = np.real(np.poly(self.zeros_zpetc)) if self.zeros_zpetc.size else np.ones(1)
        k_u = float(np.real(np.prod(1.0 - self.zeros_zpetc) ** 2)) if self.zeros_zpetc.size else 1.0
        # numerator in powers of z⁻¹: A(z⁻¹-form) * Π(z⁻¹ − z_u) (increasing powers)
        self.b = np.convolve(den, poly_u[::-1]) / (g * k_u)
        self.a = poly_s
        self.advance = (den.size - 1) - self.zeros_exact.size
        self.dc_gain_check = float(np.real(np.sum(self.b) / np.sum(self.a)))

    def apply(self, e: np.ndarray) -> np.ndarray:
        import scipy.signal  # not at import: the learner's start
        x = scipy.signal.lfilter(self.b, self.a, np.asarray(e, float))
        k = self.advance
        if k <= 0:
            return x
        return np.concatenate([x[k:], np.full(min(k, x.size), x[-1])])[: x.size]


class InverseILC(LearningLaw):
    """Inverse-model learner on the error e = r − y."""

    name = 'inverse'

    def __init__(self, settings: InverseSettings, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(dt, current_limit_a)
        self.settings = settings.validate(self.dt)
        if isinstance(model, FixedModel):
            model = model.model
        model.check_dt(self.dt)
        self.model = model
        self.inverse = StableInverse(model, settings.zero_radius)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        s = self.settings
        out = q_filter(du + s.gain * self.inverse.apply(e), self.dt, s.q_cutoff_hz, s.q_order)
        return self._project(out)
