"""PD-type iterative learning control update (pure numpy / scipy, no rclpy).

Paper eq. 14-23: the control input of trial k is u_k = F(r − y_k) + Δu_k, with F
the PD feedback. The learner updates the feed-forward after every trial,

    Δu_{k+1} = Q(Δu_k + L s_k),
    (L s)[n] = kp·s[n+λ] + kd·(s[n+λ] − s[n+λ−1])/dt,

i.e. the paper's H(s) = kp + kd·s with the derivative as a backward difference,
advanced by λ samples; s_k is the PD output u_fb (eq. 16; kp dimensionless, kd in
s) or the tracking error e = r − y (kp in A/m, kd in A·s/m). Indices past the end
of the trial are held at the last sample, indices before the start at the first.
The error then evolves as E_{k+1} = Q(1 − G_c z^λ L) E_k (eq. 22, sampled).

The lead λ = 1 compensates the one-sample delay of the sampled loop (u_n acts on
y_{n+1}): for the rigid plant with the default PD, max_ω |1 − G_c z L| is 0.52
(at 10 Hz), while λ = 0 gives 2.08 at the Nyquist frequency, so the learning
diverges. (A forward difference s[n+λ+1] − s[n+λ] with λ = 1 is in effect a
two-sample lead on the derivative and also diverges: 2.0 at Nyquist.)

Q is a zero-phase Butterworth low-pass: the ``q_order`` filter run forwards and
then backwards, both passes starting from a ZERO state. Its lifted matrix is
HᵀH with H the (lower-triangular Toeplitz) lifted Butterworth filter, so it is
symmetric positive semi-definite with ‖Q‖₂ = ‖H‖₂² ≤ max|H(e^{jω})|² = 1: it can
never break monotonic convergence. ``scipy.signal.filtfilt`` cannot do this: its
padding (default: ‖Q‖₂ ≈ 1.22 at 100 Hz, 1 kHz), ``padlen=0`` (≈ 1.05, it starts
from the steady state of the first sample) and ``method='gust'`` (≈ 1.004) all give
lifted norms above 1, so the passes use ``scipy.signal.sosfilt`` with zero
initial conditions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
import numpy as np

__all__ = ['ILCSettings', 'pd_type_update', 'q_filter', 'lead_learning_operator',
           'LEARNING_SIGNALS']

LEARNING_SIGNALS = {'feedback': 'u_fb', 'error': 'e'}


@dataclass(frozen=True)
class ILCSettings:
    """Settings of the PD-type learning law.

    Attributes
    ----------
    kp : proportional learning gain (dimensionless for 'feedback', A/m for 'error').
    kd_s : derivative learning gain (s for 'feedback', A·s/m for 'error'); the
        paper's H = 1 + kd·s with kd = m/(km·Kd) = 0.0128 s cancels the closed
        loop's lag to first order.
    lead_samples : phase lead λ [samples], >= 0.
    learning_signal : 'feedback' (PD output u_fb, paper eq. 16) or 'error' (e = r − y).
    q_cutoff_hz : Q-filter cut-off [Hz]; 0 = no Q-filter; must be below Nyquist.
    q_order : Butterworth order of one pass (the zero-phase filter has twice it).
    """

    kp: float = 1.0
    kd_s: float = 0.0128
    lead_samples: int = 1
    learning_signal: str = 'feedback'
    q_cutoff_hz: float = 0.0
    q_order: int = 2

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, dt: float | None = None) -> 'ILCSettings':
        """Raise ValueError naming the field for an invalid value (with ``dt`` [s],
        also check the cut-off against the Nyquist frequency).
        """
        for name in ('kp', 'kd_s', 'q_cutoff_hz'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                raise ValueError(f'ILCSettings.{name} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'ILCSettings.{name} must be finite, got {value!r}')
        if self.q_cutoff_hz < 0.0:
            raise ValueError(f'ILCSettings.q_cutoff_hz must be >= 0, got {self.q_cutoff_hz!r}')
        for name, low in (('lead_samples', 0), ('q_order', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f'ILCSettings.{name} must be an integer >= {low}, got {value!r}')
        if self.learning_signal not in LEARNING_SIGNALS:
            raise ValueError(f'ILCSettings.learning_signal must be one of '
                             f'{sorted(LEARNING_SIGNALS)}, got {self.learning_signal!r}')
        if dt is not None and self.q_cutoff_hz > 0.0 and self.q_cutoff_hz >= 0.5 / dt:
            raise ValueError(f'ILCSettings.q_cutoff_hz = {self.q_cutoff_hz!r} Hz must be below '
                             f'the Nyquist frequency {0.5 / dt!r} Hz')
        return self


def _as_signal(name: str, x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f'{name} must be a non-empty 1-D array, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name} contains non-finite values '
                         f'(first at sample {int(np.flatnonzero(~np.isfinite(a))[0])})')
    return a


def lead_learning_operator(signal: np.ndarray, dt: float, kp: float, kd_s: float,
                           lead_samples: int) -> np.ndarray:
    """(L s)[n] = kp·s[n+λ] + kd·(s[n+λ] − s[n+λ−1])/dt; indices past the end are
    held at the last sample, before the start at the first (the derivative is 0
    there).
    """
    s = np.asarray(signal, dtype=float)
    n = s.shape[0]
    idx = np.arange(n) + int(lead_samples)
    s0 = s[np.minimum(idx, n - 1)]
    s1 = s[np.clip(idx - 1, 0, n - 1)]
    return kp * s0 + (kd_s / dt) * (s0 - s1)


def q_filter(x: np.ndarray, dt: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass with zero initial conditions (forward pass,
    then backward pass); returns a copy of ``x`` when ``cutoff_hz`` is 0.
    """
    x = np.asarray(x, dtype=float)
    if cutoff_hz == 0.0:
        return x.copy()
    import scipy.signal  # here, not at import: the learner starts ~0.7 s sooner without it
    sos = _butter_sos(order, float(cutoff_hz), 1.0 / float(dt))
    forward = scipy.signal.sosfilt(sos, x)
    return scipy.signal.sosfilt(sos, forward[::-1])[::-1].copy()


_SOS_CACHE: dict[tuple[int, float, float], np.ndarray] = {}


def _butter_sos(order: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    key = (order, cutoff_hz, fs_hz)
    sos = _SOS_CACHE.get(key)
    if sos is None:
        import scipy.signal
        sos = scipy.signal.butter(order, cutoff_hz, btype='low', fs=fs_hz, output='sos')
        _SOS_CACHE[key] = sos
    return sos


def pd_type_update(delta_u: np.ndarray, signal: np.ndarray, dt: float,
                   settings: ILCSettings) -> np.ndarray:
    """Δu_{k+1} = Q(Δu_k + L·s_k) [A]; O(N).

    Parameters
    ----------
    delta_u : Δu_k [A], N values (the feed-forward used in trial k).
    signal : learning signal s_k of trial k, N values: u_fb [A] or e [m] as
        ``settings.learning_signal`` says.
    dt : sample time [s].
    settings : the learning law.
    """
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    settings.validate(dt)
    du = _as_signal('delta_u', delta_u)
    s = _as_signal('signal', signal)
    if du.shape != s.shape:
        raise ValueError(f'delta_u ({du.size} samples) and signal ({s.size} samples) differ '
                         'in length')
    out = du + lead_learning_operator(s, dt, settings.kp, settings.kd_s, settings.lead_samples)
    return q_filter(out, dt, settings.q_cutoff_hz, settings.q_order)
