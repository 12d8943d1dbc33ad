"""Lifted convergence of the other learning laws (``ilc_controller.laws``):
:func:`analyze_law` builds the lifted Δu iteration of a law by applying its own
``update`` to unit vectors, for its design model and for a second "true" model; LTV
models (friction linearised) are taken along a given velocity, the true plant's as
well as the design's. :func:`law_frequency_gain`: a law's stationary λ(ω). Pure
numpy / scipy (no rclpy).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np


from .learning_circles import check_freqs, sos_response
from .lifted_iteration import RHO_TOL

__all__ = ['LawPrediction', 'LawReport', 'lifted_law_matrix', 'law_prediction', 'analyze_law',
           'law_frequency_gain', 'coupled_law_prediction']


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
    if rho > 1.0 + RHO_TOL or (rho >= 1.0 - RHO_TOL and sigma > 1.0 + RHO_TOL):
        verdict = 'divergent'
    elif sigma < 1.0 - RHO_TOL:
        verdict = 'monotonic'
    elif rho >= 1.0 - RHO_TOL:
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


def coupled_law_prediction(law: Any, model: Any, n: int) -> tuple[LawPrediction, int]:
    """The verdict of a MIMO law over all joints (``laws.MIMO_LAWS``, built on ``model``,
    an ``ilc_model.mimo_model.MimoModel``) on that coupled model, lifted on ``n`` samples
    per joint (M from the law's own ``update`` on unit vectors, as ``lifted_law_matrix``),
    and the dead samples per joint left out (the trailing inputs that reach no sample of
    the window and the leading outputs no input reaches).
    """
    m, n = model.n_inputs, int(n)
    p = model.lifted(n)                                   # (m n, m n), blocks by channel
    size = m * n
    zero = np.asarray(law.update(np.zeros((m, n)), {'e': np.zeros((m, n))}))
    mm = np.empty((size, size))
    for j in range(size):
        u = np.zeros(size)
        u[j] = 1.0
        step = law.update(u.reshape(m, n), {'e': -p[:, j].reshape(m, n)})
        mm[:, j] = (np.asarray(step) - zero).ravel()
    tol = 1e-12 * max(float(np.max(np.abs(p))), 1e-300)
    cols = (np.abs(p).sum(axis=0) > tol).reshape(m, n)   # input (i, t) reaches the window
    rows = (np.abs(p).sum(axis=1) > tol).reshape(m, n)   # output (i, t) is reached
    tail = min(n - 1 - int(np.flatnonzero(c)[-1]) if c.any() else n for c in cols)
    lead = min(int(np.flatnonzero(r)[0]) if r.any() else n for r in rows)
    dead = max(tail, lead)
    live_in = [i * n + t for i in range(m) for t in range(n - dead)]
    dead_in = [i * n + t for i in range(m) for t in range(n - dead, n)]
    seen = [i * n + t for i in range(m) for t in range(dead, n)]
    unseen = [i * n + t for i in range(m) for t in range(dead)]
    order_in, order_out = live_in + dead_in, unseen + seen
    return (law_prediction(getattr(model, 'name', 'coupled model'),
                           mm[np.ix_(order_in, order_in)], p[np.ix_(order_out, order_in)],
                           m * dead), dead)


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
    - gradient: λ = 1 − β P̄_d P_t (β of the last update, else from the H∞ norm); so is
      mimo_gradient on one joint;
    - inverse: λ = |H_Q|² (1 − γ P̂⁻¹ P_t), P̂⁻¹ the stable inverse with its advance;
      mimo_inverse on one joint: the same with P̂⁻¹ = 1/P_d (minimum phase only).
    """
    f = check_freqs(freqs_hz)
    name = getattr(law, 'name', '')
    if name == 'inverse':
        p_d = law.model
    elif name in ('mimo_norm_optimal', 'mimo_gradient', 'mimo_inverse'):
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
    if name in ('gradient', 'mimo_gradient'):
        beta = law.beta
        if not math.isfinite(beta):
            beta = law.settings.step_fraction * 2.0 / (1.001 * p_d.hinf_norm()) ** 2
        return 1.0 - beta * np.conj(gd) * gt
    if name in ('inverse', 'mimo_inverse'):
        s = law.settings
        # mimo_inverse on one joint (minimum phase only): P̂⁻¹ = 1/P_d exactly
        h_inv = law.inverse.frequency_response(f) if name == 'inverse' else 1.0 / gd
        return _q_gain(s.q_cutoff_hz, s.q_order, p_d.dt, f) * (1.0 - s.gain * h_inv * gt)
    raise ValueError(f'no frequency view for the law {name!r}')


def _q_gain(cutoff_hz: float, order: int, dt: float, f: np.ndarray) -> np.ndarray:
    """|H_Q(e^{jω dt})|² of the zero-phase Butterworth Q-filter at ``f`` [Hz] (1: none)."""
    if cutoff_hz <= 0.0:
        return np.ones_like(f)
    import scipy.signal
    sos = scipy.signal.butter(order, cutoff_hz, btype='low', fs=1.0 / dt, output='sos')
    return np.abs(sos_response(sos, np.exp(2j * np.pi * f * dt))) ** 2
