"""Constrained norm-optimal ILC: one sparse quadratic program per iteration (OSQP).

The norm-optimal step of ``norm_optimal`` with hard limits on the next feed-forward
Δu_k+1 = Δu_k + δ [A]:

    min_δ  Σ_n q (e_n − z_n)² + s δ_n² + r (u_n + δ_n)²
    s.t.   |u_n + δ_n| <= current_limit_a                      (the drive's current)
           |(u + δ)_n+1 − (u + δ)_n| <= rate_limit_a_per_s · dt  (0 = none)
           |e_n − z_n| <= error_tube_m                          (0 = none)

with z = P δ the design model's prediction (e_k+1 = e_k − P δ). Solved in the sparse
state-space form, never the lifted N × N matrix: the variables are δ_n, the states
ξ_1 .. ξ_N−1, the dynamics ξ_n+1 = A_n ξ_n +
B_n δ_n equality rows (z_n = C_n ξ_n + D_n δ_n enters the cost), so the KKT matrix is
banded (a few non-zeros per sample) and OSQP's sparse LDLᵀ costs O(N). Each state is
scaled by the peak of its impulse response and the output by √q (every variable O(1)).
For a fixed (LTI) model the matrices do not change
from iteration to iteration: the solver is set up once and each update changes only
the linear cost and the bounds, warm-started from the last iteration's solution
(primal and dual). Solution polished (OSQP's active-set refinement); an update whose
QP is not solved (e.g. an infeasible tube) raises ValueError.

Without active constraints the optimum is the ``norm_optimal`` step. With them the QP
is not a linear map of e_k: the lifted convergence verdict of the design study does
not apply (it runs the predicted trials instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .base import ModelBasedLaw, check_number, trial_signal

__all__ = ['ConstrainedSettings', 'ConstrainedILC', 'qp_matrices']


@dataclass(frozen=True)
class ConstrainedSettings:
    """Weights as ``NormOptimalSettings`` and the limits of the QP.

    Attributes
    ----------
    error_weight : Q [1/m²] > 0; change_weight : S [1/A²] > 0; input_weight : R [1/A²] >= 0.
    rate_limit_a_per_s : |d(Δu)/dt| bound [A/s] (0 = none).
    error_tube_m : |e_k+1| bound on the predicted error [m] (0 = none).
    tolerance : OSQP's absolute and relative tolerance (scaled variables), > 0.
    max_iterations : OSQP's ADMM iteration limit, >= 1.
    """

    error_weight: float = 1e10
    change_weight: float = 1.0
    input_weight: float = 0.0
    rate_limit_a_per_s: float = 0.0
    error_tube_m: float = 0.0
    tolerance: float = 1e-7
    max_iterations: int = 100000

    @property
    def linear(self) -> bool:
        """No rate or tube limit: without a current limit the update is the linear
        norm-optimal step (a lifted verdict applies); with one it is not.
        """
        return self.rate_limit_a_per_s == 0.0 and self.error_tube_m == 0.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'error_weight', self.error_weight, 0.0, low_inclusive=False)
        check_number(owner, 'change_weight', self.change_weight, 0.0, low_inclusive=False)
        check_number(owner, 'input_weight', self.input_weight, 0.0)
        check_number(owner, 'rate_limit_a_per_s', self.rate_limit_a_per_s, 0.0)
        check_number(owner, 'error_tube_m', self.error_tube_m, 0.0)
        check_number(owner, 'tolerance', self.tolerance, 0.0, low_inclusive=False)
        it = self.max_iterations
        if isinstance(it, bool) or not isinstance(it, (int, np.integer)) or it < 1:
            raise ValueError(f'{owner}.max_iterations must be an integer >= 1, got {it!r}')


def _per_sample(x: np.ndarray, n: int, shape: tuple[int, ...]) -> np.ndarray:
    x = np.asarray(x, float)
    return x if x.ndim == len(shape) + 1 else np.broadcast_to(x, (n,) + shape)


def _blocks(model: Any, n: int, sq: float) -> tuple[np.ndarray, ...]:
    """The scaled model per sample: A (N, ns, ns), B, C (N, ns), D (N,) of the states
    ξ̂ = ξ / σ (σ_i: the peak of state i's impulse response, from the first sample's A,
    B) and the output √q·z, so that every variable of the QP is O(1) in A.
    """
    from ilc_model.design_model import powers_times
    ns = model.n_states
    a, b = _per_sample(model.a, n, (ns, ns)), _per_sample(model.b, n, (ns,))
    c, d = _per_sample(model.c, n, (ns,)), _per_sample(model.d, n, ())
    try:
        sigma = np.max(np.abs(powers_times(a[0], b[0], max_len=100_000)), axis=0)
    except ValueError:                        # not stable: no scaling
        sigma = np.ones(ns)
    sigma = np.where(sigma > 0.0, sigma, 1.0)
    return (a * sigma[None, None, :] / sigma[None, :, None], b / sigma, sq * c * sigma,
            sq * d)


def qp_matrices(model: Any, n: int, sq: float, s_plus_r: float, rate: bool,
                tube: bool) -> tuple[Any, Any]:
    """(P, A) of the QP over x = [δ (N), ξ̂_1..ξ̂_N−1 ((N−1)·ns)] (``_blocks``: Â, B̂, Ĉ,
    D̂ = √q D), the cost ½ Σ (√q e_n − ẑ_n)² + ½ (s + r) δ_n² + r u_n δ_n with
    ẑ_n = Ĉ_n ξ̂_n + D̂_n δ_n = √q z_n; constraint rows: dynamics (N−1)·ns, input N (δ_n),
    [rate N−1], [tube N (ẑ_n)]. Both scipy.sparse CSC (imported here, so that importing
    the laws stays cheap).
    """
    import scipy.sparse as sp
    ns = model.n_states
    a, b, c, d = _blocks(model, n, sq)
    nx = (n - 1) * ns
    i_x = n + np.arange(nx).reshape(n - 1, ns)      # column of ξ̂_k (k = 1 .. N−1)
    # P (upper triangle): δ_n δ_n: s + r + D̂²; ξ̂ ξ̂: Ĉ Ĉᵀ; ξ̂_n δ_n: D̂ Ĉ
    cc = c[1:, :, None] * c[1:, None, :]
    p_rows = [np.arange(n), np.repeat(i_x, ns, 1).ravel(), np.repeat(np.arange(1, n), ns)]
    p_cols = [np.arange(n), np.tile(i_x, (1, ns)).ravel(), i_x.ravel()]
    p_vals = [s_plus_r + d * d, cc.ravel(), (d[1:, None] * c[1:]).ravel()]
    p_mat = sp.csc_matrix((np.concatenate(p_vals), (np.concatenate(p_rows),
                                                    np.concatenate(p_cols))),
                          shape=(n + nx, n + nx))
    p_mat = sp.triu(p_mat, format='csc')           # Ĉ Ĉᵀ given whole: keep its upper half
    rows, cols, vals = [], [], []

    def put(r: np.ndarray, col: np.ndarray, v: np.ndarray) -> None:
        rows.append(np.ravel(r))
        cols.append(np.ravel(col))
        vals.append(np.ravel(v))
    # dynamics, row (k, i) for k = 0 .. N−2: ξ̂_k+1 − Â_k ξ̂_k − B̂_k δ_k = 0
    r_dyn = np.arange(nx).reshape(n - 1, ns)
    put(r_dyn, i_x, np.ones(nx))
    put(r_dyn, np.repeat(np.arange(n - 1)[:, None], ns, 1), -b[:n - 1])
    put(np.broadcast_to(r_dyn[1:, :, None], (n - 2, ns, ns)),
        np.broadcast_to(i_x[:-1, None, :], (n - 2, ns, ns)), -a[1:n - 1])
    row = nx
    put(row + np.arange(n), np.arange(n), np.ones(n))          # input: u + δ in the limit
    row += n
    if rate:
        put(row + np.arange(n - 1), np.arange(n - 1), -np.ones(n - 1))
        put(row + np.arange(n - 1), np.arange(1, n), np.ones(n - 1))
        row += n - 1
    if tube:                                                     # ẑ_n = Ĉ ξ̂_n + D̂ δ_n
        put(np.broadcast_to(row + np.arange(1, n)[:, None], (n - 1, ns)), i_x, c[1:])
        put(row + np.arange(n), np.arange(n), d)
        row += n
    a_mat = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(row, n + nx))
    return p_mat, a_mat


class ConstrainedILC(ModelBasedLaw):
    """Constrained norm-optimal learner on e = r − y; ``update(delta_u, trial)``; the
    returned Δu is within ±current_limit_a by construction (``limit_active``: the
    optimum touches the limit). ``iterations`` / ``status``: OSQP's of the last update.
    """

    name = 'constrained'

    def __init__(self, settings: ConstrainedSettings, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(settings, model, dt, current_limit_a)
        self._solver: Any = None
        self._key: tuple[int, int] | None = None
        self.iterations = 0
        self.status = ''

    def _setup(self, model: Any, n: int) -> Any:
        import osqp
        s = self.settings
        p_mat, a_mat = qp_matrices(model, n, math.sqrt(s.error_weight),
                                   s.change_weight + s.input_weight,
                                   s.rate_limit_a_per_s > 0.0, s.error_tube_m > 0.0)
        solver = osqp.OSQP()
        zeros = np.zeros(a_mat.shape[0])
        solver.setup(p_mat, np.zeros(a_mat.shape[1]), a_mat, zeros, zeros, verbose=False,
                     polishing=True, eps_abs=s.tolerance, eps_rel=s.tolerance,
                     max_iter=int(s.max_iterations), polish_refine_iter=10, check_termination=5,
                     eps_prim_inf=1e-8, eps_dual_inf=1e-8)
        return solver

    def _bounds(self, model: Any, e: np.ndarray,
                u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The linear cost and the bounds (l, u) of the QP for the data e [m] and the
        feed-forward u [A].
        """
        s, n = self.settings, e.size
        sq = math.sqrt(s.error_weight)
        _, _, c, d = _blocks(model, n, sq)
        qlin = np.concatenate([s.input_weight * u - sq * e * d,
                               (-sq * e[1:, None] * c[1:]).ravel()])
        lim = self.current_limit_a
        lo = [np.zeros((n - 1) * model.n_states), -lim - u]
        hi = [lo[0], lim - u]
        if s.rate_limit_a_per_s > 0.0:
            step, du = s.rate_limit_a_per_s * self.dt, np.diff(u)
            lo.append(-step - du)
            hi.append(step - du)
        if s.error_tube_m > 0.0:
            lo.append(sq * (e - s.error_tube_m))
            hi.append(sq * (e + s.error_tube_m))
        return qlin, np.concatenate(lo), np.concatenate(hi)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        du = self._check_delta_u(delta_u)
        n = du.size
        if n < 3:
            raise ValueError(f'the constrained law needs at least 3 samples, got {n}')
        e = trial_signal(trial, 'e', n, self.name)
        model = self.source.model_for(trial, n)
        lim = self.current_limit_a
        u0 = np.clip(du, -lim, lim) if math.isfinite(lim) else du
        key = (id(model), n)
        if self._solver is None or key != self._key or model.ltv:
            self._solver, self._key = self._setup(model, n), key
        qlin, lo, hi = self._bounds(model, e, u0)
        self._solver.update(q=qlin, l=lo, u=hi)
        res = self._solver.solve()
        self.iterations, self.status = int(res.info.iter), str(res.info.status)
        # solved, solved inaccurate, or the iteration limit (its last iterate, ``status``
        # says so); infeasible or non-convex: refused
        import osqp
        accepted = {osqp.constant(k) for k in ('OSQP_SOLVED', 'OSQP_SOLVED_INACCURATE',
                                               'OSQP_MAX_ITER_REACHED')}
        if res.info.status_val not in accepted or res.x is None \
                or not np.all(np.isfinite(res.x)):
            raise ValueError(f'constrained ILC: the QP was not solved (OSQP: {res.info.status})')
        new = u0 + res.x[:n]
        if math.isfinite(lim):
            new = np.clip(new, -lim, lim)              # OSQP's tolerance: stay inside
            self.limited_samples = int(np.count_nonzero(np.abs(new) >= lim * (1 - 1e-6)))
        else:
            self.limited_samples = 0
        self.limit_active = self.limited_samples > 0
        return new
