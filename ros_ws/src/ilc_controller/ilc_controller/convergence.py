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

The parts: :mod:`ilc_controller.learning_circles` (view 1),
:mod:`ilc_controller.lifted_iteration` (view 2), :mod:`ilc_controller.linear_trial`
(view 3), :mod:`ilc_controller.law_convergence` (4); :func:`analyze_convergence`
here puts views 1-3 together for one PD-type design.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilc_model.lifted import lifted_toeplitz
from ilc_model.pd_loop import SampledClosedLoop, markov_parameters, sampled_closed_loop

from .ilc import ILCSettings
from .learning_circles import (check_freqs, continuous_learning_map, default_frequency_grid,
                               learning_circle, q_filter_gain, sampled_learning_map, signal_row)
from .lifted_iteration import (RHO_TOL, lifted_iteration_matrix, lifted_learning_operator,
                               lifted_q_filter, relative_degree)
from .linear_trial import PredictedError, apply_du, free_trial, predict_converged_error, trial_model

__all__ = ['ConvergenceReport', 'analyze_convergence']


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
    c = _circles(plant, dt, pd_kp, pd_kd, settings, loop, freqs_sampled_hz, freqs_continuous_hz)
    lifted = _lifted(plant, dt, pd_kp, pd_kd, settings, loop, n_lift, messages)
    verdict = _verdict(lifted, messages)
    transient = c.s_val > 1.0
    if transient:
        hidden = ('; the finite-horizon rho < 1 hides it (rho of a nearly lower-triangular M '
                  'is set by its diagonal)' if lifted.rho < 1.0 else '')
        messages.append(f'sampled learning circle {c.s_val:.3f} > 1 at {c.s_hz:.4g} Hz: on a '
                        f'long trial that frequency grows by up to {c.s_val:.3f}x per iteration '
                        f'(converges, then diverges)' + hidden)
    if c.c_val < 1.0 <= c.s_val:
        messages.append('the continuous-time circle (paper eq. 23) is met but the sampled one is '
                        'not: sampling and the one-sample delay break it')
    flagged = verdict == 'divergent' or transient
    lifted_err, lifted_start_s, predicted = math.nan, math.nan, None
    if reference is not None:
        if verdict != 'divergent':
            lifted_err, lifted_start_s = _lifted_error(
                lifted, settings, loop, dt, reference, disturbance, initial_position_m)
        if predict:
            predicted = predict_converged_error(plant, reference, pd_kp, pd_kd, settings,
                                                disturbance, initial_position_m,
                                                max_iterations=max_iterations)
            if not predicted.converged and verdict != 'divergent':
                messages.append('the whole-trial iteration did not converge although the lifted '
                                'horizon does: transient growth on the long trial')
    return ConvergenceReport(
        learning_signal=settings.learning_signal, lead_samples=int(settings.lead_samples),
        q_cutoff_hz=float(settings.q_cutoff_hz), circle_continuous=c.c_val,
        circle_continuous_hz=c.c_hz, circle_sampled=c.s_val, circle_sampled_hz=c.s_hz,
        circle_sampled_nyquist=float(c.nyq), n_lift=n_lift, relative_degree=lifted.mu,
        rho=lifted.rho, sigma_max=lifted.sigma, rho_full=lifted.rho_full,
        sigma_full=lifted.sigma_full, verdict=verdict, transient_growth=transient,
        flagged=flagged, lifted_max_abs_error_m=lifted_err, lifted_start_s=lifted_start_s,
        predicted=predicted, messages=tuple(messages),
        runtime_s=time.perf_counter() - t0, freqs_continuous_hz=c.fc, continuous_map=c.cmap,
        continuous_curve=c.c_curve, freqs_sampled_hz=c.fs, sampled_map=c.smap,
        sampled_curve=c.s_curve)


@dataclass(frozen=True)
class _Circles:
    """The learning circles: continuous (fc [Hz], map, max, where, curve), sampled
    (fs, map, max, where, curve) and the sampled value at Nyquist.
    """

    fc: np.ndarray
    cmap: np.ndarray
    c_val: float
    c_hz: float
    c_curve: np.ndarray
    fs: np.ndarray
    smap: np.ndarray
    s_val: float
    s_hz: float
    s_curve: np.ndarray
    nyq: float


def _circles(plant: Any, dt: float, pd_kp: float, pd_kd: float, settings: ILCSettings,
             loop: SampledClosedLoop, freqs_sampled_hz: np.ndarray | None,
             freqs_continuous_hz: np.ndarray | None) -> _Circles:
    """View 1: the continuous and sampled learning circles on their grids [Hz]."""
    fc = (default_frequency_grid(dt, continuous=True) if freqs_continuous_hz is None
          else check_freqs(freqs_continuous_hz))
    fs = default_frequency_grid(dt) if freqs_sampled_hz is None else check_freqs(freqs_sampled_hz)
    cmap = continuous_learning_map(plant, pd_kp, pd_kd, settings, fc)
    c_val, c_hz, c_curve = learning_circle(cmap, q_filter_gain(settings, fc), fc)
    smap = sampled_learning_map(plant, dt, pd_kp, pd_kd, settings, fs, loop=loop)
    s_val, s_hz, s_curve = learning_circle(smap, q_filter_gain(settings, fs, dt), fs)
    f_nyq = np.array([0.5 / dt])
    nyq = learning_circle(sampled_learning_map(plant, dt, pd_kp, pd_kd, settings, f_nyq, loop=loop),
                          q_filter_gain(settings, f_nyq, dt), f_nyq)[0]
    return _Circles(fc, cmap, c_val, c_hz, c_curve, fs, smap, s_val, s_hz, s_curve, nyq)


@dataclass(frozen=True)
class _Lifted:
    """The lifted matrices on n_lift samples: Markov row, relative degree μ, P, L, Q,
    M = Q(I − L P) whole and as judged (``m``: the observed samples without a Q-filter),
    and their ρ and σ.
    """

    row: np.ndarray
    mu: int
    p: np.ndarray
    l_op: np.ndarray
    q: np.ndarray
    m_full: np.ndarray
    rho_full: float
    sigma_full: float
    m: np.ndarray
    rho: float
    sigma: float


def _lifted(plant: Any, dt: float, pd_kp: float, pd_kd: float, settings: ILCSettings,
            loop: SampledClosedLoop, n_lift: int, messages: list[str]) -> _Lifted:
    """View 2: the lifted iteration matrix, its ρ and σ (the decoupled trailing block
    of eigenvalues 1 left out without a Q-filter, noted in ``messages``).
    """
    row = signal_row(loop, plant, pd_kp, pd_kd, settings.learning_signal)
    h = markov_parameters(loop, n_lift, row)
    mu = relative_degree(h)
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
    return _Lifted(row, mu, p, l_op, q, m_full, rho_full, sigma_full, m, rho, sigma)


def _verdict(lifted: _Lifted, messages: list[str]) -> str:
    """'divergent' (ρ >= 1), 'monotonic' (σ < 1) or 'asymptotic only'."""
    if lifted.rho >= 1.0 - RHO_TOL:
        diag = np.diag(lifted.m)
        if np.allclose(diag, diag[0], atol=1e-12) and abs(abs(diag[0]) - 1.0) < 1e-9:
            messages.append('M is (nearly) unit lower triangular: L P has no diagonal, i.e. the '
                            'lead does not cover the relative degree of the sampled loop '
                            f'({lifted.mu} sample(s)); use lead_samples >= {lifted.mu}')
        return 'divergent'
    return 'monotonic' if lifted.sigma < 1.0 else 'asymptotic only'


def _lifted_error(lifted: _Lifted, settings: ILCSettings, loop: SampledClosedLoop, dt: float,
                  reference: Any, disturbance: Any,
                  initial_position_m: float) -> tuple[float, float]:
    """View 3 on the lifted horizon: max|e| [m] at the fixed point (I − M)Δu∞ = Q L d on
    the window of the reference where it leaves rest, and the window's start [s].
    """
    from types import SimpleNamespace
    n_lift = lifted.p.shape[0]
    nr = int(np.asarray(reference.position).size)
    nh = min(n_lift, nr)
    i0 = _first_active_sample(reference, disturbance, dt, initial_position_m)
    i0 = max(0, min(i0 - _WINDOW_MARGIN, nr - nh))
    lifted_start_s = i0 * dt
    short = SimpleNamespace(
        dt=dt, position=np.asarray(reference.position, float)[i0:i0 + nh],
        velocity=np.asarray(reference.velocity, float)[i0:i0 + nh])
    shifted = None if disturbance is None else _Shifted(disturbance, lifted_start_s)
    model = trial_model(loop, nh)
    free = free_trial(model, short, shifted, initial_position_m)
    d = free['u_fb' if settings.learning_signal == 'feedback' else 'e']
    if nh == n_lift:
        pp, ll, qq, mm = lifted.p, lifted.l_op, lifted.q, lifted.m_full
    else:
        hh = markov_parameters(loop, nh, lifted.row)
        pp, ll, qq = lifted_toeplitz(hh), lifted_learning_operator(nh, dt, settings), \
            lifted_q_filter(nh, dt, settings)
        mm = lifted_iteration_matrix(pp, ll, qq)
    rhs = qq @ (ll @ d)
    mu = lifted.mu
    if settings.q_cutoff_hz == 0.0 and 0 < mu < nh:
        k_obs = nh - mu
        du = np.zeros(nh)
        du[:k_obs] = np.linalg.solve(np.eye(k_obs) - mm[:k_obs, :k_obs], rhs[:k_obs])
    else:
        du = np.linalg.solve(np.eye(nh) - mm, rhs)
    return float(np.max(np.abs(apply_du(model, free, du)['e']))), lifted_start_s
