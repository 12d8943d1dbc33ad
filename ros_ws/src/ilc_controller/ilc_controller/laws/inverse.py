"""Inverse-model ILC: Δu_{k+1} = Q(Δu_k + γ P̂⁻¹ e_k) with a stable inverse P̂⁻¹ of the
LTI closed-loop model and the zero-phase Q-filter of ``ilc``; e = r − y [m], Δu [A].

``zeros.zeros_poles`` factors P(z) = h_r Π(z − z_i) / Π(z − p_j) from the state space
(delay r = the first non-zero Markov parameter; a zero at the origin is a zero, not
round-off). With ρ = ``zero_radius`` the zeros split three ways:

- |z| < ρ (z_s): inverted exactly by a causal filter with poles at z_s;
- |z| > 1/ρ (z_u, non-minimum phase), ``nmp_method = 'stable_inversion'``: inverted
  exactly on the infinite horizon (Devasia, Chen & Paden 1996; Zou & Devasia 1999,
  "Preview-based stable-inversion"): 1/(z − z_u) = −(1/z_u) / (1 − z/z_u) is an
  anti-causal stable filter, run backwards in time (its preview of the future error);
- ρ <= |z| <= 1/ρ (z_c: on or near the unit circle, e.g. the ZOH sampling zero
  near −1), and z_u when ``nmp_method = 'zpetc'``: no stable exact inverse exists
  (or it rings for too long), Tomizuka's zero phase error tracking (ZPETC) replaces
  1/Π(z − z_c) by Π(z⁻¹ − z_c) / Π(1 − z_c)²: P P̂⁻¹ = |Π(e^{jω} − z_c)|² / Π(1 − z_c)²,
  real, positive, 1 at DC, but not 1 (gain 1 does not remove the error in one step).

P̂⁻¹ = z^(r + #z_u + #z_c) · k · F(z⁻¹) · G(z), F causal (zeros at the poles p_j
and at 1/z_c, poles at z_s), G anti-causal (poles at z_u): ``apply`` runs G
backwards, F forwards, then advances by r + #z_u + #z_c samples. Beyond the end of
the trial the error is taken as held at its last value (both filters start from
that steady state, the advance reads the continuation), before its start as zero:
for the exact model, no z_c and no Q-filter, e_{k+1} = (1 − γ) e_k on the samples
r … N−1 up to the pre-actuation cut at the start, of size ~|z_u|^(−M) for an error
at rest (zero) over its first M samples. The first r samples cannot be changed by
any Δu. O(N) per update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..ilc import q_filter
from ilc_model.design_model import FixedModel
from .base import LearningLaw, check_number, trial_signal
from .zeros import zeros_poles

__all__ = ['InverseSettings', 'InverseILC', 'StableInverse', 'NMP_METHODS']

#: How zeros with |z| > 1/zero_radius are inverted (module docstring).
NMP_METHODS = ('stable_inversion', 'zpetc')


@dataclass(frozen=True)
class InverseSettings:
    """Attributes
    ----------
    gain : learning gain γ (dimensionless), in (0, 2); 1 = full inverse step.
    zero_radius : ρ in (0, 1]: zeros with ρ <= |z| <= 1/ρ are handled by ZPETC, those
        inside by the exact causal inverse, those outside as ``nmp_method`` says.
    q_cutoff_hz : zero-phase Butterworth Q-filter cut-off [Hz] (0 = none; below
        Nyquist).
    q_order : Butterworth order of one Q pass (>= 1).
    nmp_method : zeros with |z| > 1/ρ: 'stable_inversion' (exact, anti-causal, the
        default) or 'zpetc' (zero phase, not exact; a shorter preview).
    """

    gain: float = 0.5
    zero_radius: float = 0.9
    q_cutoff_hz: float = 100.0
    q_order: int = 2
    nmp_method: str = 'stable_inversion'

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'gain', self.gain, 0.0, False, 2.0, False)
        check_number(owner, 'zero_radius', self.zero_radius, 0.0, False, 1.0)
        check_number(owner, 'q_cutoff_hz', self.q_cutoff_hz, 0.0)
        o = self.q_order
        if isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 1:
            raise ValueError(f'{owner}.q_order must be an integer >= 1, got {o!r}')
        if self.nmp_method not in NMP_METHODS:
            raise ValueError(f'{owner}.nmp_method must be one of {list(NMP_METHODS)}, '
                             f'got {self.nmp_method!r}')

    def validate(self, dt: float) -> 'InverseSettings':
        if self.q_cutoff_hz > 0.0 and self.q_cutoff_hz >= 0.5 / dt:
            raise ValueError(f'InverseSettings.q_cutoff_hz = {self.q_cutoff_hz!r} Hz must be '
                             f'below the Nyquist frequency {0.5 / dt!r} Hz')
        return self


def _poly(roots: np.ndarray) -> np.ndarray:
    """Π(1 − r x) in increasing powers of x (real: roots in conjugate pairs)."""
    return np.real(np.poly(roots)) if roots.size else np.ones(1)


class StableInverse:
    """P̂⁻¹ of an LTI ``DesignModel`` (module docstring); ``apply(e)`` O(N).

    Attributes
    ----------
    delay : r, the model's delay [samples] (``zeros.relative_degree``).
    model_mismatch : max |1 − P·P_zp⁻¹| of the zeros/poles factorisation against the
        state-space response (``zeros.zeros_poles``; ~1e-13 for the Table-1 loops).
    zeros_exact, zeros_anticausal, zeros_zpetc : the zeros z_s, z_u, z_c.
    b, a, advance : P̂⁻¹(z) = z^advance · b(z⁻¹) / a(z⁻¹) as a rational function
        (coefficients in increasing powers of z⁻¹), for its frequency response only:
        the roots of ``a`` outside the unit circle (z_u) are realised anti-causally by
        ``apply``, never by lfilter(b, a). advance = r + #z_c.
    shift : the advance ``apply`` uses after its two filters, r + #z_u + #z_c.
    """

    def __init__(self, model: Any, zero_radius: float,
                 nmp_method: str = InverseSettings.nmp_method) -> None:
        if model.ltv:
            raise ValueError(f'{model.name}: the inverse law needs an LTI model')
        if nmp_method not in NMP_METHODS:
            raise ValueError(f'nmp_method must be one of {list(NMP_METHODS)}, got {nmp_method!r}')
        zp = zeros_poles(model)
        self.dt = model.dt
        self.delay = zp.delay
        self.model_mismatch = zp.mismatch
        size = np.abs(zp.zeros)
        inside = size < zero_radius
        outside = (size > 1.0 / zero_radius) & (nmp_method == 'stable_inversion')
        self.zeros_exact = zp.zeros[inside]
        self.zeros_anticausal = zp.zeros[outside]
        self.zeros_zpetc = zp.zeros[~inside & ~outside]
        k_c = complex(np.prod(1.0 - self.zeros_zpetc) ** 2)
        if abs(k_c) <= 1e-12:
            raise ValueError(f'{model.name}: the model has a zero at z = 1 (no DC gain): '
                             'it cannot be inverted')
        z_s, z_u, z_c = self.zeros_exact, self.zeros_anticausal, self.zeros_zpetc
        # ZPETC: 1/Π(z − z_c) ≈ Π(z⁻¹ − z_c)/k_c = Π(−z_c)/k_c · Π(1 − z⁻¹/z_c);
        # NMP:   1/Π(z − z_u) = Π(−1/z_u) / Π(1 − z/z_u).
        self._k = float(np.real(np.prod(-z_c) / k_c * np.prod(-1.0 / z_u))) / zp.gain
        self._f_zeros = np.concatenate([zp.poles, 1.0 / z_c])    # F(z⁻¹): Π(1 − w z⁻¹) ...
        self._f_poles = z_s                                      # ... / Π(1 − z_s z⁻¹)
        self._g_poles = 1.0 / z_u                                # G(z) = 1/Π(1 − z/z_u)
        self.shift = zp.delay + z_u.size + z_c.size
        # rational form: G(z) = Π(−z_u) z^(−#z_u) / Π(1 − z_u z⁻¹)
        self.b = _poly(self._f_zeros) * (self._k * float(np.real(np.prod(-z_u))))
        self.a = np.convolve(_poly(z_s), _poly(z_u))
        self.advance = zp.delay + z_c.size
        self.dc_gain_check = float(np.real(self.frequency_response(np.zeros(1))[0]))
        self._sos_f, self._sos_g = self._sections()

    def _sections(self) -> tuple[np.ndarray, np.ndarray | None]:
        import scipy.signal
        f_z, f_p = self._f_zeros, self._f_poles
        pad = np.zeros(f_z.size - f_p.size)                      # F is proper in z⁻¹
        sos_f = scipy.signal.zpk2sos(f_z, np.concatenate([f_p, pad]), 1.0)
        if self._g_poles.size == 0:
            return sos_f, None
        g_p = self._g_poles                                      # in reversed time q = z⁻¹
        return sos_f, scipy.signal.zpk2sos(np.zeros(g_p.size), g_p, 1.0)

    def frequency_response(self, freqs_hz: np.ndarray) -> np.ndarray:
        """P̂⁻¹(e^{jω dt}) at ``freqs_hz`` [Hz] [A/m]: advance, causal and anti-causal
        parts (the response of ``apply`` on a long trial, away from its ends).
        """
        z = np.exp(2j * np.pi * np.asarray(freqs_hz, float).reshape(-1) * self.dt)[:, None]
        zi = 1.0 / z
        f = np.prod(1.0 - self._f_zeros * zi, axis=-1) / np.prod(1.0 - self._f_poles * zi, axis=-1)
        g = 1.0 / np.prod(1.0 - self._g_poles * z, axis=-1)
        return self._k * z[:, 0] ** self.shift * f * g

    def apply(self, e: np.ndarray) -> np.ndarray:
        """P̂⁻¹ e [A] for the error e [m] of one trial (module docstring)."""
        import scipy.signal  # not at import: the learner's start
        e = np.asarray(e, dtype=float)
        if e.size == 0:
            return e.copy()
        held = e[-1]
        x = e
        if self._sos_g is not None:     # G backwards, from the steady state of the held end
            zi = scipy.signal.sosfilt_zi(self._sos_g) * held
            x = scipy.signal.sosfilt(self._sos_g, e[::-1], zi=zi)[0][::-1]
            held = held / float(np.real(np.prod(1.0 - self._g_poles)))
        x = np.concatenate([x, np.full(self.shift, held)])
        y = scipy.signal.sosfilt(self._sos_f, x)
        return self._k * y[self.shift:]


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
        self.inverse = StableInverse(model, settings.zero_radius, settings.nmp_method)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        e = trial_signal(trial, 'e', du.size, self.name)
        s = self.settings
        out = q_filter(du + s.gain * self.inverse.apply(e), self.dt, s.q_cutoff_hz, s.q_order)
        return self._project(out)
