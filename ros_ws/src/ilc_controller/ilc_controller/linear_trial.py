"""The PD loop's trial on the exact ZOH linear model (closed loop as FFT convolution
with the Markov parameters, O(N log N) per trial) and the PD-type iteration run on it
to convergence: the predicted converged error [m] of a whole trial. Pure numpy /
scipy (no rclpy).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilc_model.design_model import causal_filter
from ilc_model.lifted import impulse_responses
from ilc_model.pd_loop import SampledClosedLoop, sampled_closed_loop

from .ilc import ILCSettings, pd_type_update

__all__ = ['LinearTrialModel', 'trial_model', 'free_trial', 'apply_du', 'linear_trial',
           'PredictedError', 'predict_converged_error']


@dataclass
class LinearTrialModel:
    """Impulse responses of the sampled closed loop (``loop``) to Δu (or w) and F_dist."""

    h_y: np.ndarray      # Δu or w → y
    h_k: np.ndarray      # Δu or w → K x
    g_y: np.ndarray      # F_dist → y
    g_k: np.ndarray      # F_dist → K x
    loop: SampledClosedLoop


def trial_model(loop: SampledClosedLoop, n: int) -> LinearTrialModel:
    h = impulse_responses(loop.a_cl, np.vstack([loop.c_y, loop.k]),
                          np.column_stack([loop.gamma_i, loop.gamma_d]), n)
    return LinearTrialModel(h[0, 0], h[1, 0], h[0, 1], h[1, 1], loop)


def free_trial(model: LinearTrialModel, reference: Any, disturbance: Any,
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
    model = trial_model(loop, int(np.asarray(reference.position).size))
    out = free_trial(model, reference, disturbance, initial_position_m)
    du = np.zeros_like(out['r']) if delta_u is None else np.asarray(delta_u, float)
    return apply_du(model, out, du)


def apply_du(model: LinearTrialModel, free: dict[str, np.ndarray],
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
    model = trial_model(loop, n)
    free = free_trial(model, reference, disturbance, initial_position_m)
    key = 'u_fb' if settings.learning_signal == 'feedback' else 'e'
    du = np.zeros(n) if delta_u0 is None else np.asarray(delta_u0, float).copy()
    hist: list[float] = []
    converged = False
    k = 0
    while True:
        tr = apply_du(model, free, du)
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
