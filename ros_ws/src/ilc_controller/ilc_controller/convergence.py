"""Convergence analysis of the PD-type ILC design, before any trial runs.

Pure numpy / scipy (no rclpy). Units SI; sign conventions as in ``ilc.py``: the
learning signal of trial k is s_k = d − P·Δu_k (d: its value with Δu = 0, P the
map from the feed-forward to the signal), the update Δu_{k+1} = Q(Δu_k + L·s_k).

Design model: the linear part of a ``LinearFrictionPlant`` (Coulomb friction left
out), the PD u_fb = Kp·(r − y) + Kd·(ṙ − v) = w − K·x with K = Kp·c_y + Kd·c_v, and
the sample order of the nodes: y_n, v_n measured, u_n = u_fb,n + Δu_n held (ZOH)
over [t_n, t_n+1]. Sampled closed loop

    x_n+1 = A_cl x_n + Γ (Δu_n + w_n) + Γ_d F_n,   A_cl = Φ − Γ K,

so P(z) = c (zI − A_cl)⁻¹ Γ with c = K (learning from u_fb) or c = c_y (from e);
its Markov parameters are h_0 = 0 (Δu_n acts on s_n+1 first), h_i = c A_cl^(i−1) Γ.

Three views of the same iteration:

1. Learning circle (paper eq. 22-23). Continuous: max_ω |Q(jω)|·|1 − P_c(jω)H(jω)|
   with H = kp + kd·s and P_c = G_c = FG/(1 + FG) for 'feedback' (eq. 17-18) or
   G/(1 + FG) for 'error'; |Q(jω)| is the analog Butterworth magnitude squared (the
   zero-phase pair). Sampled: max_ω |H_Q(e^jω)|²·|1 − L(e^jω)P(e^jω)| with
   L(z) = z^λ (kp + kd (1 − z⁻¹)/dt), exactly ``ilc.lead_learning_operator``.
   Evaluated on a frequency grid by direct complex solves (no FFT), Nyquist
   included.
2. Lifted system on a short horizon N_lift (dense N_lift × N_lift, never the whole
   trial): M = Q(I − L P) with P the Toeplitz matrix of the Markov parameters, L the
   lead/PD operator with the end-of-trial hold (``lead_learning_operator`` applied
   to the identity) and Q the zero-phase filter (``q_filter`` applied to unit
   vectors). ρ(M) < 1: asymptotic convergence; ‖M‖₂ < 1: monotonic convergence of
   Δu in the 2-norm. The last μ feed-forward samples (μ = relative degree, 1 here)
   act on no sample of the learning signal inside the trial; without a Q-filter
   they are a decoupled block of eigenvalues exactly 1 (they integrate a
   converging signal, harmless), so ρ and σ are then taken on the other samples.
3. Predicted converged error: the fixed point (I − M)Δu∞ = Q L d on the lifted
   horizon (first N_lift samples of the reference), and, for the whole trial, the
   iteration itself run to convergence with ``ilc.pd_type_update`` on the exact
   ZOH linear model (closed loop as FFT convolution with the Markov parameters,
   O(N log N) per trial).

4. The other learning laws (``ilc_controller.laws``): ``analyze_law`` builds the
   lifted Δu iteration of a law by applying its own ``update`` to unit vectors, for
   its design model and for a second "true" model (the learning-circle view is for
   the PD-type law only). LTV models (friction linearised) are taken along a given
   velocity, the true plant's as well as the design's.

Caveat: a lifted M for these systems is nearly lower triangular, so ρ(M) is set by
its diagonal (1 − (kp + kd/dt)·h_1 for λ = 1) and says nothing of the transients. On
a long trial (10⁴ samples) the iteration behaves like the frequency response: if
the sampled learning-circle value exceeds 1 at some frequency (λ = 0: 2.08 at
Nyquist), components there grow by that factor per trial until the finite-horizon
convergence eventually takes over: "converges, then diverges" in practice. Such a
design is flagged even when ρ < 1.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .ilc import ILCSettings, lead_learning_operator, pd_type_update, q_filter
from ilc_model.design_model import causal_filter
from ilc_model.lifted import impulse_responses, lifted_toeplitz
from ilc_model.pd_loop import SampledClosedLoop, markov_parameters, sampled_closed_loop

__all__ = ['SampledClosedLoop', 'ConvergenceReport', 'PredictedError', 'sampled_closed_loop',
           'continuous_learning_map', 'sampled_learning_map', 'q_filter_gain', 'learning_circle',
           'impulse_responses', 'markov_parameters', 'lifted_toeplitz', 'lifted_learning_operator',
           'lifted_q_filter',
           'lifted_iteration_matrix', 'linear_trial', 'predict_converged_error',
           'analyze_convergence', 'LawPrediction', 'LawReport', 'lifted_law_matrix',
           'analyze_law', 'law_frequency_gain', 'learning_operator_response', 'law_prediction',
           'measured_learning_circle']

_RHO_TOL = 1e-9


# --------------------------------------------------------------------- models

def _signal_row(loop: SampledClosedLoop | None, plant: Any, pd_kp: float, pd_kd: float,
                learning_signal: str) -> np.ndarray:
    if learning_signal == 'feedback':
        return pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)
    if learning_signal == 'error':
        return np.asarray(plant.c_y, float)
    raise ValueError(f"learning_signal must be 'feedback' or 'error', got {learning_signal!r}")


def _freqs(freqs_hz: np.ndarray) -> np.ndarray:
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
    f = _freqs(freqs_hz)
    s = 2j * np.pi * f
    a = np.asarray(plant.a, float)
    b = np.asarray(plant.b_i, float)
    k = pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)
    c = _signal_row(None, plant, pd_kp, pd_kd, settings.learning_signal)
    p = _resolvent(a - np.outer(b, k), b, c, s)
    return p * (settings.kp + settings.kd_s * s)


def sampled_learning_map(plant: Any, dt: float, pd_kp: float, pd_kd: float,
                         settings: ILCSettings, freqs_hz: np.ndarray,
                         loop: SampledClosedLoop | None = None) -> np.ndarray:
    """L(z)·P(z) at z = exp(j 2π f dt): L(z) = z^λ (kp + kd (1 − z⁻¹)/dt), P(z) =
    c (zI − A_cl)⁻¹ Γ; the sampled learning circle is |1 − L P| < 1.
    """
    f = _freqs(freqs_hz)
    loop = loop or sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    z = np.exp(2j * np.pi * f * dt)
    c = _signal_row(loop, plant, pd_kp, pd_kd, settings.learning_signal)
    p = _resolvent(loop.a_cl, loop.gamma_i, c, z)
    return learning_operator_response(settings, f, dt) * p


def learning_operator_response(settings: ILCSettings, freqs_hz: np.ndarray,
                               dt: float) -> np.ndarray:
    """L(z) = z^λ (kp + kd (1 − z⁻¹)/dt) at z = exp(j 2π f dt) (``ilc.lead_learning_operator``)."""
    z = np.exp(2j * np.pi * _freqs(freqs_hz) * dt)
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


def _sos_response(sos: np.ndarray, z: np.ndarray) -> np.ndarray:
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
    f = _freqs(freqs_hz)
    fc = float(settings.q_cutoff_hz)
    if fc == 0.0:
        return np.ones_like(f)
    if dt is None:
        return 1.0 / (1.0 + (f / fc) ** (2 * settings.q_order))
    import scipy.signal  # here: the design check at every start does not wait for it
    sos = scipy.signal.butter(settings.q_order, fc, btype='low', fs=1.0 / dt, output='sos')
    return np.abs(_sos_response(sos, np.exp(2j * np.pi * f * dt))) ** 2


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
def lifted_learning_operator(n: int, dt: float, settings: ILCSettings) -> np.ndarray:
    """L (n × n) of ``lead_learning_operator``, end-of-trial hold included: the
    operator applied to the identity (it indexes along axis 0, so column j is L e_j).
    """
    return lead_learning_operator(np.eye(int(n)), dt, settings.kp, settings.kd_s,
                                  settings.lead_samples)


def lifted_q_filter(n: int, dt: float, settings: ILCSettings) -> np.ndarray:
    """Q (n × n) of ``q_filter`` (zero-phase, zero initial state): column j = Q e_j."""
    n = int(n)
    if settings.q_cutoff_hz == 0.0:
        return np.eye(n)
    q = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[j] = 1.0
        q[:, j] = q_filter(e, dt, settings.q_cutoff_hz, settings.q_order)
        e[j] = 0.0
    return q


def lifted_iteration_matrix(p: np.ndarray, l_op: np.ndarray, q: np.ndarray) -> np.ndarray:
    """M = Q(I − L P): Δu_k+1 = M Δu_k + Q L d."""
    n = p.shape[0]
    return q @ (np.eye(n) - l_op @ p)


def _relative_degree(h: np.ndarray) -> int:
    scale = float(np.max(np.abs(h))) if h.size else 0.0
    if scale == 0.0:
        return h.size
    nz = np.flatnonzero(np.abs(h) > 1e-12 * scale)
    return int(nz[0])


# ------------------------------------------------------------ linear trials


@dataclass
class _LinearTrialModel:
    h_y: np.ndarray      # Δu or w → y
    h_k: np.ndarray      # Δu or w → K x
    g_y: np.ndarray      # F_dist → y
    g_k: np.ndarray      # F_dist → K x
    loop: SampledClosedLoop


def _trial_model(loop: SampledClosedLoop, n: int) -> _LinearTrialModel:
    h = impulse_responses(loop.a_cl, np.vstack([loop.c_y, loop.k]),
                          np.column_stack([loop.gamma_i, loop.gamma_d]), n)
    return _LinearTrialModel(h[0, 0], h[1, 0], h[0, 1], h[1, 1], loop)


def _free_trial(model: _LinearTrialModel, reference: Any, disturbance: Any,
                initial_position_m: float) -> dict[str, np.ndarray]:
    loop = model.loop
    r = np.asarray(reference.position, float)
    rd = np.asarray(reference.velocity, float)
    n = r.size
    w = loop.pd_kp * (r - initial_position_m) + loop.pd_kd * rd
    t = np.arange(n) * loop.dt
    f = np.zeros(n) if disturbance is None else np.array([disturbance.force_at(ti) for ti in t])
    y = causal_filter(model.h_y, w) + causal_filter(model.g_y, f) + initial_position_m
    kx = causal_filter(model.h_k, w) + causal_filter(model.g_k, f)
    return {'r': r, 'y': y, 'e': r - y, 'u_fb': w - kx}


def linear_trial(plant: Any, reference: Any, pd_kp: float, pd_kd: float,
                 delta_u: np.ndarray | None = None, disturbance: Any = None,
                 initial_position_m: float = 0.0) -> dict[str, np.ndarray]:
    """One trial of the linear design model (exact ZOH, Coulomb left out), O(N log N).

    Same sample order and keys (r, y, e, u_fb, u_ff, u) as
    ``ilc_controller.closed_loop.simulate_closed_loop`` without noise or saturation;
    ``disturbance.force_at(t_n)`` is held over each sample.
    """
    loop = sampled_closed_loop(plant, float(reference.dt), pd_kp, pd_kd)
    model = _trial_model(loop, int(np.asarray(reference.position).size))
    out = _free_trial(model, reference, disturbance, initial_position_m)
    du = np.zeros_like(out['r']) if delta_u is None else np.asarray(delta_u, float)
    return _apply_du(model, out, du)


def _apply_du(model: _LinearTrialModel, free: dict[str, np.ndarray],
              du: np.ndarray) -> dict[str, np.ndarray]:
    dy = causal_filter(model.h_y, du)
    dkx = causal_filter(model.h_k, du)
    y = free['y'] + dy
    u_fb = free['u_fb'] - dkx
    return {'r': free['r'], 'y': y, 'e': free['r'] - y, 'u_fb': u_fb, 'u_ff': du.copy(),
            'u': u_fb + du}


@dataclass(frozen=True)
class PredictedError:
    """Result of iterating the learning law on the linear model over a whole trial.

    Attributes
    ----------
    method : how it was obtained (text).
    max_abs_error_m : max|e| of the last trial computed [m] (converged: the limit).
    converged : the update changed Δu by less than ``tol`` (relative, ∞-norm).
    iterations : trials run after trial 0.
    best_max_abs_error_m, best_iteration : the smallest max|e| seen and its trial.
    history_m : max|e| of every trial, 0 .. iterations.
    """

    method: str
    max_abs_error_m: float
    converged: bool
    iterations: int
    best_max_abs_error_m: float
    best_iteration: int
    history_m: tuple[float, ...] = field(repr=False, default=())


def predict_converged_error(plant: Any, reference: Any, pd_kp: float, pd_kd: float,
                            settings: ILCSettings, disturbance: Any = None,
                            initial_position_m: float = 0.0, max_iterations: int = 300,
                            tol: float = 1e-9,
                            delta_u0: np.ndarray | None = None) -> PredictedError:
    """Iterate Δu_k+1 = ``pd_type_update``(Δu_k, s_k) on the linear model to convergence.

    Stops when ‖Δu_k+1 − Δu_k‖∞ <= tol·max(‖Δu_k+1‖∞, 1e-12 A) (converged), when
    max|e| exceeds 1e3 × its best and 1 m or is not finite (diverged), or after
    ``max_iterations``.
    """
    dt = float(reference.dt)
    settings.validate(dt)
    loop = sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    n = int(np.asarray(reference.position).size)
    model = _trial_model(loop, n)
    free = _free_trial(model, reference, disturbance, initial_position_m)
    key = 'u_fb' if settings.learning_signal == 'feedback' else 'e'
    du = np.zeros(n) if delta_u0 is None else np.asarray(delta_u0, float).copy()
    hist: list[float] = []
    converged = False
    k = 0
    while True:
        tr = _apply_du(model, free, du)
        peak = float(np.max(np.abs(tr['e'])))
        hist.append(peak)
        if not math.isfinite(peak) or (peak > 1.0 and peak > 1e3 * min(hist)):
            break
        if converged or k >= max_iterations:
            break
        new = pd_type_update(du, tr[key], dt, settings)
        step = float(np.max(np.abs(new - du)))
        converged = step <= tol * max(float(np.max(np.abs(new))), 1e-12)
        du = new
        k += 1
    best = int(np.nanargmin(np.where(np.isfinite(hist), hist, np.nan)))
    return PredictedError(
        method=(f'iterated pd_type_update on the linear ZOH model over the whole trial '
                f'({n} samples; Coulomb friction left out)'),
        max_abs_error_m=hist[-1], converged=converged, iterations=len(hist) - 1,
        best_max_abs_error_m=hist[best], best_iteration=best, history_m=tuple(hist))


_WINDOW_MARGIN = 10


class _Shifted:
    """A force source shifted in time: force_at(t) = source.force_at(t + offset_s)."""

    def __init__(self, source: Any, offset_s: float) -> None:
        self.source, self.offset_s = source, float(offset_s)

    def force_at(self, t: float) -> float:
        return self.source.force_at(t + self.offset_s)


def _first_active_sample(reference: Any, disturbance: Any, dt: float,
                         initial_position_m: float) -> int:
    """First sample where the reference leaves rest at the initial position or the
    disturbance is non-zero (N if never).
    """
    r = np.asarray(reference.position, float)
    rd = np.asarray(reference.velocity, float)
    active = (r != initial_position_m) | (rd != 0.0)
    if disturbance is not None:
        t = np.arange(r.size) * dt
        active |= np.array([disturbance.force_at(ti) != 0.0 for ti in t])
    idx = np.flatnonzero(active)
    return int(idx[0]) if idx.size else r.size


# ------------------------------------------------------------------- report
@dataclass(frozen=True)
class ConvergenceReport:
    """Convergence figures of one ILC design (see the module docstring).

    Attributes
    ----------
    learning_signal, lead_samples, q_cutoff_hz : the design analysed.
    circle_continuous, circle_continuous_hz : max_ω |Q|·|1 − P_c H| and where [Hz].
    circle_sampled, circle_sampled_hz : max_ω |Q|²·|1 − L P| (sampled) and where [Hz].
    circle_sampled_nyquist : its value at the Nyquist frequency.
    n_lift : lifted horizon [samples]; relative_degree : μ (dead trailing inputs).
    rho, sigma_max : spectral radius and largest singular value of M = Q(I − LP)
        (on the samples the learning signal sees when there is no Q-filter).
    rho_full, sigma_full : the same of the whole N_lift × N_lift matrix.
    verdict : 'monotonic' (σ < 1), 'asymptotic only' (ρ < 1 <= σ), 'divergent' (ρ >= 1).
    transient_growth : sampled circle > 1: long trials grow before they converge.
    flagged : divergent or transient growth (the command exits with 2).
    lifted_max_abs_error_m : max|e| at the lifted fixed point on n_lift samples of
        the reference from ``lifted_start_s`` [m] (nan when divergent or no reference).
    lifted_start_s : start of that window [s]: the leading samples at rest (reference
        constant at the initial position, no disturbance) are skipped, less a margin
        of 10 samples (the loop is time-invariant and at rest there, so the window is
        a trial of its own).
    predicted : the whole-trial iteration (None without a reference).
    messages : human-readable findings.
    runtime_s : wall time of the analysis [s].
    """

    learning_signal: str
    lead_samples: int
    q_cutoff_hz: float
    circle_continuous: float
    circle_continuous_hz: float
    circle_sampled: float
    circle_sampled_hz: float
    circle_sampled_nyquist: float
    n_lift: int
    relative_degree: int
    rho: float
    sigma_max: float
    rho_full: float
    sigma_full: float
    verdict: str
    transient_growth: bool
    flagged: bool
    lifted_max_abs_error_m: float
    lifted_start_s: float
    predicted: PredictedError | None
    messages: tuple[str, ...]
    runtime_s: float
    freqs_continuous_hz: np.ndarray = field(repr=False)
    continuous_map: np.ndarray = field(repr=False)
    continuous_curve: np.ndarray = field(repr=False)
    freqs_sampled_hz: np.ndarray = field(repr=False)
    sampled_map: np.ndarray = field(repr=False)
    sampled_curve: np.ndarray = field(repr=False)

    def summary(self) -> str:
        """Multi-line text of the figures."""
        lines = [
            f'ILC design: learning from {self.learning_signal!r}, lead {self.lead_samples} '
            f'sample(s), Q-filter '
            f'{"none" if self.q_cutoff_hz == 0 else f"{self.q_cutoff_hz:g} Hz"}',
            f'learning circle, continuous (eq. 23): max |Q||1 - Gc H| = '
            f'{self.circle_continuous:.4f} at {self.circle_continuous_hz:.4g} Hz',
            f'learning circle, sampled (ZOH, z^lambda L): max |Q|^2 |1 - L P| = '
            f'{self.circle_sampled:.4f} at {self.circle_sampled_hz:.4g} Hz '
            f'(Nyquist: {self.circle_sampled_nyquist:.4f})',
            f'lifted M = Q(I - L P), N_lift = {self.n_lift} '
            f'(relative degree {self.relative_degree}): rho = {self.rho:.4f}, '
            f'sigma_max = {self.sigma_max:.4f} '
            f'(whole matrix: rho = {self.rho_full:.4f}, sigma = {self.sigma_full:.4f})',
            f'verdict: {self.verdict}'
            + (' + TRANSIENT GROWTH on long trials' if self.transient_growth else ''),
        ]
        if math.isfinite(self.lifted_max_abs_error_m):
            lines.append(f'lifted fixed point on {self.n_lift} samples from t = '
                         f'{self.lifted_start_s:g} s: max|e| = {self.lifted_max_abs_error_m:.3e} m')
        p = self.predicted
        if p is not None:
            if p.converged:
                lines.append(f'predicted converged max|e| = {p.max_abs_error_m:.3e} m '
                             f'(after {p.iterations} iterations; {p.method})')
            else:
                lines.append(f'not converged after {p.iterations} iterations: max|e| = '
                             f'{p.max_abs_error_m:.3e} m, best {p.best_max_abs_error_m:.3e} m at '
                             f'iteration {p.best_iteration} ({p.method})')
        lines.extend(f'note: {m}' for m in self.messages)
        lines.append(f'analysis time {self.runtime_s:.2f} s')
        return '\n'.join(lines)


def analyze_convergence(plant: Any, dt: float, pd_kp: float, pd_kd: float,
                        settings: ILCSettings, n_lift: int = 400, reference: Any = None,
                        disturbance: Any = None, initial_position_m: float = 0.0,
                        predict: bool = True, max_iterations: int = 300,
                        freqs_sampled_hz: np.ndarray | None = None,
                        freqs_continuous_hz: np.ndarray | None = None) -> ConvergenceReport:
    """Learning circles, lifted ρ and σ, verdict and predicted error of a design.

    Parameters
    ----------
    plant : the design plant (``LinearFrictionPlant``; its Coulomb friction is ignored).
    dt : sample time [s].
    pd_kp, pd_kd : PD gains Kp [A/m], Kd [A·s/m].
    settings : the learning law.
    n_lift : lifted horizon [samples] (dense n_lift² matrices; O(n_lift³) work).
    reference, disturbance : for the predicted converged error (a ``Reference``; a
        force source with ``force_at(t)``); without a reference nothing is predicted.
    predict : run the whole-trial iteration (else only the lifted fixed point).
    """
    t0 = time.perf_counter()
    settings.validate(dt)
    n_lift = int(n_lift)
    if n_lift < 4:
        raise ValueError(f'n_lift must be >= 4, got {n_lift!r}')
    loop = sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    messages: list[str] = []

    # 1. learning circles
    fc = (default_frequency_grid(dt, continuous=True) if freqs_continuous_hz is None
          else _freqs(freqs_continuous_hz))
    fs = default_frequency_grid(dt) if freqs_sampled_hz is None else _freqs(freqs_sampled_hz)
    cmap = continuous_learning_map(plant, pd_kp, pd_kd, settings, fc)
    c_val, c_hz, c_curve = learning_circle(cmap, q_filter_gain(settings, fc), fc)
    smap = sampled_learning_map(plant, dt, pd_kp, pd_kd, settings, fs, loop=loop)
    s_val, s_hz, s_curve = learning_circle(smap, q_filter_gain(settings, fs, dt), fs)
    f_nyq = np.array([0.5 / dt])
    nyq = learning_circle(sampled_learning_map(plant, dt, pd_kp, pd_kd, settings, f_nyq, loop=loop),
                          q_filter_gain(settings, f_nyq, dt), f_nyq)[0]

    # 2. lifted matrices
    row = _signal_row(loop, plant, pd_kp, pd_kd, settings.learning_signal)
    h = markov_parameters(loop, n_lift, row)
    mu = _relative_degree(h)
    p = lifted_toeplitz(h)
    l_op = lifted_learning_operator(n_lift, dt, settings)
    q = lifted_q_filter(n_lift, dt, settings)
    m_full = lifted_iteration_matrix(p, l_op, q)
    rho_full = float(np.max(np.abs(np.linalg.eigvals(m_full))))
    sigma_full = float(np.linalg.norm(m_full, 2))
    if settings.q_cutoff_hz == 0.0 and 0 < mu < n_lift:
        m = m_full[: n_lift - mu, : n_lift - mu]
        rho = float(np.max(np.abs(np.linalg.eigvals(m))))
        sigma = float(np.linalg.norm(m, 2))
        messages.append(f'the last {mu} feed-forward sample(s) act on no sample of the learning '
                        f'signal within the trial: a decoupled eigenvalue 1 (harmless), left out '
                        f'of rho and sigma')
    else:
        m, rho, sigma = m_full, rho_full, sigma_full
    if rho >= 1.0 - _RHO_TOL:
        verdict = 'divergent'
        diag = np.diag(m)
        if np.allclose(diag, diag[0], atol=1e-12) and abs(abs(diag[0]) - 1.0) < 1e-9:
            messages.append('M is (nearly) unit lower triangular: L P has no diagonal, i.e. the '
                            'lead does not cover the relative degree of the sampled loop '
                            f'({mu} sample(s)); use lead_samples >= {mu}')
    elif sigma < 1.0:
        verdict = 'monotonic'
    else:
        verdict = 'asymptotic only'
    transient = s_val > 1.0
    if transient:
        hidden = ('; the finite-horizon rho < 1 hides it (rho of a nearly lower-triangular M '
                  'is set by its diagonal)' if rho < 1.0 else '')
        messages.append(f'sampled learning circle {s_val:.3f} > 1 at {s_hz:.4g} Hz: on a long '
                        f'trial that frequency grows by up to {s_val:.3f}x per iteration '
                        f'(converges, then diverges)' + hidden)
    if c_val < 1.0 <= s_val:
        messages.append('the continuous-time circle (paper eq. 23) is met but the sampled one is '
                        'not: sampling and the one-sample delay break it')
    flagged = verdict == 'divergent' or transient

    # 3. predicted error
    lifted_err = math.nan
    lifted_start_s = math.nan
    predicted = None
    if reference is not None:
        from types import SimpleNamespace
        nr = int(np.asarray(reference.position).size)
        nh = min(n_lift, nr)
        if verdict != 'divergent':
            i0 = _first_active_sample(reference, disturbance, dt, initial_position_m)
            i0 = max(0, min(i0 - _WINDOW_MARGIN, nr - nh))
            lifted_start_s = i0 * dt
            short = SimpleNamespace(
                dt=dt, position=np.asarray(reference.position, float)[i0:i0 + nh],
                velocity=np.asarray(reference.velocity, float)[i0:i0 + nh])
            shifted = None if disturbance is None else _Shifted(disturbance, lifted_start_s)
            model = _trial_model(loop, nh)
            free = _free_trial(model, short, shifted, initial_position_m)
            d = free['u_fb' if settings.learning_signal == 'feedback' else 'e']
            if nh == n_lift:
                pp, ll, qq, mm = p, l_op, q, m_full
            else:
                hh = markov_parameters(loop, nh, row)
                pp, ll, qq = lifted_toeplitz(hh), lifted_learning_operator(nh, dt, settings), \
                    lifted_q_filter(nh, dt, settings)
                mm = lifted_iteration_matrix(pp, ll, qq)
            rhs = qq @ (ll @ d)
            if settings.q_cutoff_hz == 0.0 and 0 < mu < nh:
                k_obs = nh - mu
                du = np.zeros(nh)
                du[:k_obs] = np.linalg.solve(np.eye(k_obs) - mm[:k_obs, :k_obs], rhs[:k_obs])
            else:
                du = np.linalg.solve(np.eye(nh) - mm, rhs)
            lifted_err = float(np.max(np.abs(_apply_du(model, free, du)['e'])))
        if predict:
            predicted = predict_converged_error(plant, reference, pd_kp, pd_kd, settings,
                                                disturbance, initial_position_m,
                                                max_iterations=max_iterations)
            if not predicted.converged and verdict != 'divergent':
                messages.append('the whole-trial iteration did not converge although the lifted '
                                'horizon does: transient growth on the long trial')
    return ConvergenceReport(
        learning_signal=settings.learning_signal, lead_samples=int(settings.lead_samples),
        q_cutoff_hz=float(settings.q_cutoff_hz), circle_continuous=c_val, circle_continuous_hz=c_hz,
        circle_sampled=s_val, circle_sampled_hz=s_hz, circle_sampled_nyquist=float(nyq),
        n_lift=n_lift, relative_degree=mu, rho=rho, sigma_max=sigma, rho_full=rho_full,
        sigma_full=sigma_full, verdict=verdict, transient_growth=transient, flagged=flagged,
        lifted_max_abs_error_m=lifted_err, lifted_start_s=lifted_start_s, predicted=predicted,
        messages=tuple(messages),
        runtime_s=time.perf_counter() - t0, freqs_continuous_hz=fc, continuous_map=cmap,
        continuous_curve=c_curve, freqs_sampled_hz=fs, sampled_map=smap, sampled_curve=s_curve)


# ------------------------------------------------------ the other learning laws
@dataclass(frozen=True)
class LawPrediction:
    """Lifted convergence figures of a law (``ilc_controller.laws``) on one "true" model.

    Attributes
    ----------
    model : name of the model the iteration runs on.
    rho, sigma : spectral radius and largest singular value of the lifted Δu iteration
        M (Δu_k+1 = M Δu_k + const on n_lift samples; the last ``dead`` inputs, which
        act on no sample of the error within the window, left out).
    verdict : 'monotonic' (σ < 1), 'asymptotic only' (ρ < 1 <= σ), 'non-expansive
        (slow)' (σ = ρ = 1 to 1e-9: no growth, some components learned arbitrarily
        slowly), 'divergent' (ρ > 1, or ρ = 1 < σ).
    error_sigma : ‖E‖₂ of the error iteration e_k+1 = E e_k (laws without a Q-filter:
        E = P M P⁺ on the observed samples); < 1 = the error norm falls every trial.
    """

    model: str
    rho: float
    sigma: float
    verdict: str
    error_sigma: float


@dataclass(frozen=True)
class LawReport:
    """Convergence of a learning law for its design model and, when given, a "true"
    model (as IterativeLearningControl2.jl's ``ilc_theorem`` does with an actual plant).
    """

    law: str
    n_lift: int
    dead: int
    design: LawPrediction
    true: LawPrediction | None
    messages: tuple[str, ...]
    runtime_s: float

    @property
    def flagged(self) -> bool:
        """The iteration diverges on the true model (the design model without one)."""
        return (self.true or self.design).verdict == 'divergent'

    def summary(self) -> str:
        lines = [f'learning law {self.law}: lifted Δu iteration on N_lift = {self.n_lift} samples '
                 f'({self.dead} dead trailing input(s) left out)']
        for label, p in (('design model', self.design), ('true model', self.true)):
            if p is None:
                continue
            lines.append(f'{label} ({p.model}): rho = {p.rho:.6f}, sigma_max = {p.sigma:.6f}, '
                         f'error-iteration norm = {p.error_sigma:.4f}: verdict {p.verdict}')
        lines.extend(f'note: {m}' for m in self.messages)
        lines.append(f'analysis time {self.runtime_s:.2f} s')
        return '\n'.join(lines)


def lifted_law_matrix(law: Any, p_true: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
    """M with Δu_k+1 = M Δu_k + c for e_k = d − P_true Δu_k: column j is
    ``law.update(e_j, {'e': −P_true e_j, 'v': v})`` (the law is affine in (Δu, e);
    the current limit must not be active).
    """
    n = p_true.shape[0]
    eye = np.eye(n)
    vel = np.zeros(n) if v is None else np.asarray(v, float)
    zero = law.update(np.zeros(n), {'e': np.zeros(n), 'v': vel})
    m = np.empty((n, n))
    for j in range(n):
        m[:, j] = law.update(eye[:, j], {'e': -p_true[:, j], 'v': vel}) - zero
    return m


def law_prediction(name: str, m: np.ndarray, p: np.ndarray, dead: int) -> LawPrediction:
    """The verdict of a lifted Δu iteration M (n × n) with the lifted map P of the
    model it runs on, the last ``dead`` inputs (which reach no sample of the window) left
    out (``LawPrediction``).
    """
    k = m.shape[0] - dead
    mo = m[:k, :k]
    rho = float(np.max(np.abs(np.linalg.eigvals(mo))))
    sigma = float(np.linalg.norm(mo, 2))
    if rho > 1.0 + _RHO_TOL or (rho >= 1.0 - _RHO_TOL and sigma > 1.0 + _RHO_TOL):
        verdict = 'divergent'
    elif sigma < 1.0 - _RHO_TOL:
        verdict = 'monotonic'
    elif rho >= 1.0 - _RHO_TOL:
        # e.g. gradient ILC: M = I − βPᵀP, σ = ρ = 1 − βσ_min(P)² (no growth anywhere, but
        # components where P has almost no gain are learned arbitrarily slowly)
        verdict = 'non-expansive (slow)'
    else:
        verdict = 'asymptotic only'
    # error iteration on the samples the inputs reach: e ↦ (I − P L) e with P's
    # observed block (rows dead.., columns ..k) square and invertible
    po = p[dead:, :k]
    try:
        err = po @ mo @ np.linalg.inv(po)
        error_sigma = float(np.linalg.norm(err, 2))
    except np.linalg.LinAlgError:
        error_sigma = math.nan
    return LawPrediction(name, rho, sigma, verdict, error_sigma)


def analyze_law(law: Any, design_model: Any, true_model: Any = None, n_lift: int = 200,
                v: np.ndarray | None = None) -> LawReport:
    """Lifted convergence of ``law`` (built with ``design_model``) for the design model
    and, with ``true_model`` (a ``laws.DesignModel``, or a source with ``model(v)``
    such as ``laws.FrictionLinearisation``), for that one: the law's own ``update``
    applied to unit vectors (so what is analysed is exactly what runs). LTV models
    are linearised along ``v`` [m/s] (default: at rest).
    """
    t0 = time.perf_counter()
    n = int(n_lift)
    if n < 4:
        raise ValueError(f'n_lift must be >= 4, got {n_lift!r}')
    messages: list[str] = []
    vel = np.zeros(n) if v is None else np.asarray(v, float)[:n]
    src = getattr(law, 'source', None)
    design = design_model
    if src is not None and getattr(src, 'ltv', False) and hasattr(src, 'model'):
        design = src.model(vel)
        messages.append("LTV design model linearised along the window's velocity "
                        f'(max |v| = {float(np.max(np.abs(vel))):.3g} m/s)')
    if getattr(law, 'needs_excitation', False):
        raise ValueError(f'{law.name}: a model-free law has no design model to analyse')
    p_d = design.lifted(n)
    h = p_d[:, 0]
    nz = np.flatnonzero(np.abs(p_d).sum(axis=0) > 0)
    dead = n - 1 - int(nz[-1]) if nz.size else n
    col = np.abs(h) > 1e-12 * max(float(np.max(np.abs(h))), 1e-300)
    lag = int(np.flatnonzero(col)[0]) if np.any(col) else n
    dead = max(dead, lag)
    pred_d = law_prediction(design.name, lifted_law_matrix(law, p_d, vel), p_d, dead)
    pred_t = None
    if true_model is not None:
        if hasattr(true_model, 'model') and not hasattr(true_model, 'lifted'):
            true_model = true_model.model(vel)
        true_model.check_dt(design.dt)
        p_t = true_model.lifted(n)
        pred_t = law_prediction(true_model.name, lifted_law_matrix(law, p_t, vel), p_t, dead)
        if pred_t.verdict == 'divergent' and pred_d.verdict != 'divergent':
            messages.append('converges for the design model but NOT for the true model: the '
                            'model error breaks the law; raise its robustness (norm_optimal: '
                            'larger change_weight; gradient: smaller step_fraction; inverse: '
                            'lower gain or Q cut-off)')
    return LawReport(law=getattr(law, 'name', type(law).__name__), n_lift=n, dead=dead,
                     design=pred_d, true=pred_t, messages=tuple(messages),
                     runtime_s=time.perf_counter() - t0)


def law_frequency_gain(law: Any, true_model: Any, freqs_hz: np.ndarray) -> np.ndarray:
    """Per-frequency iteration factor λ(ω) of a law with a fixed LTI design model P_d
    on the LTI model P_t (long-trial, stationary view: Δu_k+1 ≈ λ Δu_k per frequency;
    |λ| < 1 everywhere: the learning circle |1 − X| < 1 with X = 1 − λ).

    - norm_optimal: λ = 1 − (q P̄_d P_t + r) / (q |P_d|² + s + r) (the stationary Riccati
      solution is this Wiener filter); so are mimo_norm_optimal on one joint and
      constrained where no limit is active (the QP's optimum is then this step);
    - gradient: λ = 1 − β P̄_d P_t (β of the last update, else from the H∞ norm);
    - inverse: λ = |H_Q|² (1 − γ P̂⁻¹ P_t), P̂⁻¹ the stable inverse with its advance.
    """
    f = _freqs(freqs_hz)
    name = getattr(law, 'name', '')
    if name == 'inverse':
        p_d = law.model
    elif name == 'mimo_norm_optimal':
        p_d = getattr(law, 'siso_model', None)       # one joint's DesignModel, else None
    else:
        p_d = getattr(getattr(law, 'source', None), 'model', None)
    if p_d is None or getattr(p_d, 'ltv', True):
        raise ValueError(f'{name}: the frequency view needs a fixed LTI design model')
    gd = p_d.frequency_response(f)
    gt = true_model.frequency_response(f)
    if name in ('norm_optimal', 'mimo_norm_optimal', 'constrained'):
        s = law.settings
        q, sw, r = s.error_weight, s.change_weight, s.input_weight
        return 1.0 - (q * np.conj(gd) * gt + r) / (q * np.abs(gd) ** 2 + sw + r)
    if name == 'gradient':
        beta = law.beta
        if not math.isfinite(beta):
            beta = law.settings.step_fraction * 2.0 / (1.001 * p_d.hinf_norm()) ** 2
        return 1.0 - beta * np.conj(gd) * gt
    if name == 'inverse':
        z = np.exp(2j * np.pi * f * p_d.dt)
        h_inv = law.inverse.frequency_response(f)
        s = law.settings
        qg = np.ones_like(f)
        if s.q_cutoff_hz > 0.0:
            import scipy.signal
            sos = scipy.signal.butter(s.q_order, s.q_cutoff_hz, btype='low', fs=1.0 / p_d.dt,
                                      output='sos')
            qg = np.abs(_sos_response(sos, z)) ** 2
        return qg * (1.0 - s.gain * h_inv * gt)
    raise ValueError(f'no frequency view for the law {name!r}')
