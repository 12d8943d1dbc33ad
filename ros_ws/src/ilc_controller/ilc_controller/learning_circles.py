"""The learning circle of the PD-type law (paper eq. 22-23), continuous and sampled,
evaluated on a frequency grid [Hz] by direct complex solves (no FFT), Nyquist
included; and the zero-phase Q-filter's gain. Pure numpy / scipy (no rclpy); the
conventions are :mod:`ilc_controller.convergence`'s.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ilc_model.pd_loop import SampledClosedLoop, sampled_closed_loop

from .ilc import ILCSettings

__all__ = ['continuous_learning_map', 'sampled_learning_map', 'learning_operator_response',
           'measured_learning_circle', 'q_filter_gain', 'default_frequency_grid',
           'learning_circle', 'signal_row', 'check_freqs', 'sos_response']


def signal_row(loop: SampledClosedLoop | None, plant: Any, pd_kp: float, pd_kd: float,
               learning_signal: str) -> np.ndarray:
    """The row c of the learning signal: K = Kp·c_y + Kd·c_v (u_fb) or c_y (e)."""
    if learning_signal == 'feedback':
        return pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)
    if learning_signal == 'error':
        return np.asarray(plant.c_y, float)
    raise ValueError(f"learning_signal must be 'feedback' or 'error', got {learning_signal!r}")


def check_freqs(freqs_hz: np.ndarray) -> np.ndarray:
    """``freqs_hz`` [Hz] as a flat float array; ValueError unless finite and >= 0."""
    f = np.asarray(freqs_hz, dtype=float).reshape(-1)
    if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise ValueError('frequencies must be finite and >= 0')
    return f


def _resolvent(a: np.ndarray, b: np.ndarray, c: np.ndarray, points: np.ndarray) -> np.ndarray:
    """C (p I − a)⁻¹ b for every complex point p (batched solves, no FFT)."""
    n = a.shape[0]
    mats = points[:, None, None] * np.eye(n)[None, :, :] - a[None, :, :]
    rhs = np.broadcast_to(b.astype(complex), (points.size, n))[..., None]
    x = np.linalg.solve(mats, rhs)[..., 0]
    return x @ c


def continuous_learning_map(plant: Any, pd_kp: float, pd_kd: float, settings: ILCSettings,
                            freqs_hz: np.ndarray) -> np.ndarray:
    """P_c(jω)·H(jω) (paper: G_c·H) at ``freqs_hz`` [Hz], continuous time, no lead.

    P_c = K (sI − A + b K)⁻¹ b = FG/(1 + FG) for 'feedback' (eq. 18), c_y (...)⁻¹ b =
    G/(1 + FG) for 'error'; H = kp + kd·s. The learning circle is |1 − P_c H| < 1.
    """
    f = check_freqs(freqs_hz)
    s = 2j * np.pi * f
    a = np.asarray(plant.a, float)
    b = np.asarray(plant.b_i, float)
    k = pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)
    c = signal_row(None, plant, pd_kp, pd_kd, settings.learning_signal)
    p = _resolvent(a - np.outer(b, k), b, c, s)
    return p * (settings.kp + settings.kd_s * s)


def sampled_learning_map(plant: Any, dt: float, pd_kp: float, pd_kd: float,
                         settings: ILCSettings, freqs_hz: np.ndarray,
                         loop: SampledClosedLoop | None = None) -> np.ndarray:
    """L(z)·P(z) at z = exp(j 2π f dt): L(z) = z^λ (kp + kd (1 − z⁻¹)/dt), P(z) =
    c (zI − A_cl)⁻¹ Γ; the sampled learning circle is |1 − L P| < 1.
    """
    f = check_freqs(freqs_hz)
    loop = loop or sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    z = np.exp(2j * np.pi * f * dt)
    c = signal_row(loop, plant, pd_kp, pd_kd, settings.learning_signal)
    p = _resolvent(loop.a_cl, loop.gamma_i, c, z)
    return learning_operator_response(settings, f, dt) * p


def learning_operator_response(settings: ILCSettings, freqs_hz: np.ndarray,
                               dt: float) -> np.ndarray:
    """L(z) = z^λ (kp + kd (1 − z⁻¹)/dt) at z = exp(j 2π f dt) (``ilc.lead_learning_operator``)."""
    z = np.exp(2j * np.pi * check_freqs(freqs_hz) * dt)
    return z ** settings.lead_samples * (settings.kp + settings.kd_s * (1.0 - 1.0 / z) / dt)


def measured_learning_circle(settings: ILCSettings, frf: Any,
                             threshold: float | None = None
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The PD-type law's sampled learning circle on a measured response ``frf``
    (``frequency_response.FrequencyResponse``) where its coherence >= ``threshold``
    (default ``COHERENCE_THRESHOLD``): (freqs [Hz], L·P̂_s, |H_Q|²·|1 − L·P̂_s|), P̂_s =
    the response of the learning signal (y for 'error', the PD output for 'feedback').
    """
    from ilc_model.frequency_response import COHERENCE_THRESHOLD
    mask = frf.reliable(COHERENCE_THRESHOLD if threshold is None else threshold)
    f = frf.freqs_hz[mask]
    if settings.learning_signal == 'feedback':
        if frf.response_feedback is None:
            raise ValueError(f'{frf.name}: learning from the PD output needs its measured '
                             'response (response_feedback), which this file lacks')
        p = frf.response_feedback[mask]
    else:
        p = frf.response[mask]
    values = learning_operator_response(settings, f, frf.dt) * p if f.size else p
    curve = q_filter_gain(settings, f, frf.dt) * np.abs(1.0 - values) if f.size else p.real
    return f, values, curve


def sos_response(sos: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The response of second-order sections ``sos`` at the complex points ``z``."""
    zi = 1.0 / z
    h = np.ones_like(z)
    for b0, b1, b2, a0, a1, a2 in sos:
        h = h * (b0 + zi * (b1 + zi * b2)) / (a0 + zi * (a1 + zi * a2))
    return h


def q_filter_gain(settings: ILCSettings, freqs_hz: np.ndarray,
                  dt: float | None = None) -> np.ndarray:
    """Magnitude of the zero-phase Q-filter at ``freqs_hz``: |H_Q(e^jω)|² of the
    forward-backward Butterworth (sampled, with ``dt``) or the analog Butterworth
    1/(1 + (f/fc)^(2·order)) (continuous, ``dt`` None); ones without a Q-filter.
    """
    f = check_freqs(freqs_hz)
    fc = float(settings.q_cutoff_hz)
    if fc == 0.0:
        return np.ones_like(f)
    if dt is None:
        return 1.0 / (1.0 + (f / fc) ** (2 * settings.q_order))
    import scipy.signal  # here: the design check at every start does not wait for it
    sos = scipy.signal.butter(settings.q_order, fc, btype='low', fs=1.0 / dt, output='sos')
    return np.abs(sos_response(sos, np.exp(2j * np.pi * f * dt))) ** 2


def default_frequency_grid(dt: float, continuous: bool = False, points: int = 3000) -> np.ndarray:
    """Frequency grid [Hz]: log-spaced from 1 mHz to Nyquist (sampled) or to 100 kHz
    (continuous, past the belt mode), plus a linear grid to Nyquist, Nyquist included.
    """
    f_nyq = 0.5 / dt
    top = max(1e5, 10.0 * f_nyq) if continuous else f_nyq
    grid = [np.logspace(-3.0, math.log10(top), points),
            np.linspace(0.0, f_nyq, points // 3 + 1)[1:], np.array([f_nyq])]
    return np.unique(np.concatenate(grid))


def learning_circle(values: np.ndarray, q_gain: np.ndarray,
                    freqs_hz: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(max_ω |Q|·|1 − values|, its frequency [Hz], the curve |Q|·|1 − values|)."""
    curve = np.asarray(q_gain) * np.abs(1.0 - np.asarray(values))
    i = int(np.argmax(curve))
    return float(curve[i]), float(np.asarray(freqs_hz)[i]), curve


# --------------------------------------------------------------------- lifted
