"""Constrained norm-optimal ILC: one sparse quadratic program per iteration (OSQP).

The norm-optimal step of ``norm_optimal`` with hard limits on the next feed-forward
Δu_k+1 = Δu_k + δ [A]:

    min_δ  Σ_n q (e_n − z_n)² + s δ_n² + r (u_n + δ_n)²
    s.t.   |u_n + δ_n| <= current_limit_a                      (the feed-forward)
           |u_n + δ_n + u_fb,n + w_n| <= current_limit_a        (the total, with a loop)
           |(u + δ)_n+1 − (u + δ)_n| <= rate_limit_a_per_s · dt  (0 = none)
           |e_n − z_n| <= error_tube_m                          (0 = none)

with z = P δ the design model's prediction (e_k+1 = e_k − P δ) and, given the loop
(``LoopModel``), w = P_fb δ the PD's predicted reply (u_fb,k+1 = u_fb,k + P_fb δ, u_fb,k the
trial's); the drive limits the total current. Solved in the sparse
state-space form, never the lifted N × N matrix: the variables are δ_n, the states
ξ_1 .. ξ_N−1, the dynamics ξ_n+1 = A_n ξ_n +
B_n δ_n equality rows (z_n = C_n ξ_n + D_n δ_n enters the cost), so the KKT matrix is
banded (a few non-zeros per sample) and OSQP's sparse LDLᵀ costs O(N). Each state is
scaled by the peak of its impulse response and the output by √q (every variable O(1)).
For a fixed (LTI) model the matrices do not change
from iteration to iteration: the solver is set up once and each update changes only
the linear cost and the bounds, warm-started from the last iteration's solution
(primal and dual). Solution polished (OSQP's active-set refinement). When OSQP stops
at max_iterations, the same sparse QP goes to Clarabel (interior point), which then
solves the later updates too. The total-current QP goes to Clarabel from the start
(ADMM needs thousands of iterations on it, the interior point some 15). Clarabel keeps
its set-up between updates (only q and the bounds change). An update whose QP is not
solved (e.g. an infeasible tube) raises ValueError.

Without active constraints the optimum is the ``norm_optimal`` step. With them the QP
is not a linear map of e_k: the lifted convergence verdict of the design study does
not apply (it runs the predicted trials instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ilc_model.design_model import DesignModel

from .base import ModelBasedLaw, check_number, trial_signal

__all__ = ['ConstrainedSettings', 'ConstrainedILC', 'LoopModel', 'loop_model', 'qp_matrices',
           'feedback_states', 'interior_point']


@dataclass(frozen=True)
class ConstrainedSettings:
    """Weights as ``NormOptimalSettings`` and the limits of the QP.

    Attributes
    ----------
    error_weight : Q [1/m²] > 0; change_weight : S [1/A²] > 0; input_weight : R [1/A²] >= 0.
    rate_limit_a_per_s : |d(Δu)/dt| bound [A/s] (0 = none).
    error_tube_m : |e_k+1| bound on the predicted error [m] (0 = none).
    tolerance : OSQP's absolute and relative tolerance (scaled variables), > 0.
    max_iterations : OSQP's ADMM iteration limit, >= 1; beyond it the interior-point
        solver (Clarabel) solves the QP.
    """

    error_weight: float = 1e10
    change_weight: float = 1.0
    input_weight: float = 0.0
    rate_limit_a_per_s: float = 0.0
    error_tube_m: float = 0.0
    tolerance: float = 1e-7
    max_iterations: int = 500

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
    B) and the output √q·z, so that every variable of the QP is O(1) in A; and σ (ns,).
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
            sq * d, sigma)


def qp_matrices(model: Any, n: int, sq: float, s_plus_r: float, rate: bool,
                tube: bool, feedback: tuple[np.ndarray, float] | None = None
                ) -> tuple[Any, Any]:
    """(P, A) of the QP over x = [δ (N), ξ̂_1..ξ̂_N−1 ((N−1)·ns)] (``_blocks``: Â, B̂, Ĉ,
    D̂ = √q D), the cost ½ Σ (√q e_n − ẑ_n)² + ½ (s + r) δ_n² + r u_n δ_n with
    ẑ_n = Ĉ_n ξ̂_n + D̂_n δ_n = √q z_n; constraint rows: dynamics (N−1)·ns, input N (δ_n),
    [rate N−1], [tube N (ẑ_n)], [total current N: (1 + d_f) δ_n + c_f σ ξ̂_n, the change
    of u_ff + u_fb with ``feedback`` = (c_f (ns,), d_f), the map Δu → u_fb on the same
    states]. Both scipy.sparse CSC (imported here, so that importing the laws stays cheap).
    """
    import scipy.sparse as sp
    ns = model.n_states
    a, b, c, d, sigma = _blocks(model, n, sq)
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
    if feedback is not None:                                     # δ_n + Δu_fb,n
        c_f = np.asarray(feedback[0], float) * sigma
        put(np.broadcast_to(row + np.arange(1, n)[:, None], (n - 1, ns)), i_x,
            np.broadcast_to(c_f, (n - 1, ns)))
        put(row + np.arange(n), np.arange(n), np.full(n, 1.0 + float(feedback[1])))
        row += n
    a_mat = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(row, n + nx))
    return p_mat, a_mat


@dataclass(frozen=True, eq=False)
class LoopModel(DesignModel):
    """The map Δu [A] → y [m] of a loop (a ``DesignModel``, which every other user takes
    it as) with the loop's map Δu → u_fb [A] beside it (``feedback``; None: no controller).
    """

    feedback: DesignModel | None = None


def loop_model(loop: Any) -> LoopModel:
    """The ``LoopModel`` of a ``ilc_model.loop.FeedbackLoop`` (its two maps)."""
    out = loop.to_output
    return LoopModel(out.a, out.b, out.c, out.d, out.dt, out.name, loop.to_feedback)


def feedback_states(out: DesignModel, fb: DesignModel) -> tuple[DesignModel,
                                                                 tuple[np.ndarray, float]]:
    """(model, (c_f, d_f)): the map Δu → y (``out``) on states that also give the loop's
    u_fb = c_f ξ + d_f Δu [A] (``fb``). Two maps on the same states (the PD loop) are
    used as they are; otherwise both are stacked (block-diagonal A, the output row on the
    first block, u_fb's on the second).
    """
    if out.ltv or fb.ltv:
        raise ValueError('constrained ILC: the total-current limit needs an LTI loop')
    if out.a.shape == fb.a.shape and np.array_equal(out.a, fb.a) \
            and np.array_equal(out.b, fb.b):
        return out, (np.asarray(fb.c, float), float(fb.d))
    na, nf = out.n_states, fb.n_states
    a = np.zeros((na + nf, na + nf))
    a[:na, :na], a[na:, na:] = out.a, fb.a
    both = DesignModel(a, np.concatenate([out.b, fb.b]),
                       np.concatenate([out.c, np.zeros(nf)]), float(out.d), out.dt,
                       name=f'{out.name} with u_fb')
    return both, (np.concatenate([np.zeros(na), fb.c]), float(fb.d))


class ConstrainedILC(ModelBasedLaw):
    """Constrained norm-optimal learner on e = r − y; ``update(delta_u, trial)``; the
    returned Δu is within ±current_limit_a by construction (``limit_active``: the
    optimum touches the limit). ``iterations`` / ``status``: OSQP's of the last update.

    ``model``: a ``DesignModel`` or ``ModelSource`` (the limit bounds the feed-forward),
    or a loop with a controller (a ``LoopModel``, or a ``ilc_model.loop.FeedbackLoop``):
    then the limit bounds the total current u_ff + u_fb too, with u_fb predicted as
    trial['u_fb'] + P_fb δ (the drive's limit is on the sum).
    """

    name = 'constrained'

    def __init__(self, settings: ConstrainedSettings, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        self.feedback: tuple[np.ndarray, float] | None = None
        if hasattr(model, 'to_output'):                   # a FeedbackLoop
            model = loop_model(model)
        if isinstance(model, LoopModel) and model.feedback is not None:
            model, self.feedback = feedback_states(model, model.feedback)
        super().__init__(settings, model, dt, current_limit_a)
        self._solver: Any = None
        self._mats: tuple[Any, Any] = (None, None)
        self._interior = False
        self._key: tuple[int, int] | None = None
        self._scaled_cd: tuple[np.ndarray, ...] = ()
        self.iterations = 0
        self.status = ''

    @property
    def limits_total(self) -> bool:
        """The QP bounds the total current u_ff + u_fb (a loop and a finite limit)."""
        return self.feedback is not None and math.isfinite(self.current_limit_a)

    def _setup(self, model: Any, n: int) -> Any:
        import osqp
        s = self.settings
        p_mat, a_mat = qp_matrices(model, n, math.sqrt(s.error_weight),
                                   s.change_weight + s.input_weight,
                                   s.rate_limit_a_per_s > 0.0, s.error_tube_m > 0.0,
                                   self.feedback if self.limits_total else None)
        # the total-current rows: ADMM did not converge in 20 000 iterations, so the
        # interior point solves these QPs from the first update on
        self._mats, self._interior = (p_mat, a_mat), self.limits_total
        self._scaled_cd = _blocks(model, n, math.sqrt(s.error_weight))[2:4]   # Ĉ, D̂
        self._ip_cache: dict[str, Any] = {}              # Clarabel's, for these P and A
        if self._interior:
            return 'interior point'                    # no OSQP set-up
        solver = osqp.OSQP()
        zeros = np.zeros(a_mat.shape[0])
        solver.setup(p_mat, np.zeros(a_mat.shape[1]), a_mat, zeros, zeros, verbose=False,
                     polishing=True, eps_abs=s.tolerance, eps_rel=s.tolerance,
                     max_iter=int(s.max_iterations), polish_refine_iter=10, check_termination=5,
                     eps_prim_inf=1e-8, eps_dual_inf=1e-8)
        return solver

    def _bounds(self, model: Any, e: np.ndarray, u: np.ndarray,
                u_fb: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The linear cost and the bounds (l, u) of the QP for the data e [m], the
        feed-forward u [A] and (total-current limit) the trial's u_fb [A].
        """
        s, n = self.settings, e.size
        sq = math.sqrt(s.error_weight)
        c, d = self._scaled_cd                       # _blocks' Ĉ, D̂ of this set-up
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
        if u_fb is not None:
            lo.append(-lim - u - u_fb)
            hi.append(lim - u - u_fb)
        return qlin, np.concatenate(lo), np.concatenate(hi)

    def _solve(self, qlin: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The QP's solution x: OSQP warm-started; when it stops at its iteration limit
        (or inaccurate), the interior-point solver from scratch, which then solves every
        later QP of this set-up (a warm start from its solution did not bring OSQP under
        its limit on the saturated move). ValueError when the QP is not solved.
        """
        import osqp
        if self._interior:
            x, self.iterations, self.status = interior_point(*self._mats, qlin, lo, hi,
                                                                self.settings.tolerance,
                                                                self._ip_cache)
            if x is None:
                raise ValueError(f'constrained ILC: the QP was not solved ({self.status})')
            return x
        self._solver.update(q=qlin, l=lo, u=hi)
        res = self._solver.solve()
        self.iterations, self.status = int(res.info.iter), str(res.info.status)
        if res.info.status_val == osqp.constant('OSQP_SOLVED') and res.x is not None \
                and np.all(np.isfinite(res.x)):
            return np.asarray(res.x)
        if res.info.status_val not in {osqp.constant(k) for k in (
                'OSQP_SOLVED_INACCURATE', 'OSQP_MAX_ITER_REACHED')}:
            raise ValueError(f'constrained ILC: the QP was not solved (OSQP: {res.info.status})')
        x, iters, status = interior_point(*self._mats, qlin, lo, hi, self.settings.tolerance,
                                          self._ip_cache)
        self.iterations, self.status = self.iterations + iters, f'{self.status}; {status}'
        if x is None:
            raise ValueError(f'constrained ILC: the QP was not solved ({self.status})')
        self._interior = True
        return x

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
        u_fb = trial_signal(trial, 'u_fb', n, self.name) if self.limits_total else None
        x = self._solve(*self._bounds(model, e, u0, u_fb))
        new = u0 + x[:n]
        if math.isfinite(lim):
            new = np.clip(new, -lim, lim)              # the solver's tolerance: stay inside
            self.limited_samples = int(np.count_nonzero(np.abs(new) >= lim * (1 - 1e-6)))
        else:
            self.limited_samples = 0
        self.limit_active = self.limited_samples > 0
        return new


def interior_point(p_mat: Any, a_mat: Any, q: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   tol: float, cache: dict[str, Any] | None = None
                   ) -> tuple[np.ndarray | None, int, str]:
    """Minimise ½xᵀPx + qᵀx s.t. lo <= Ax <= hi by Clarabel (interior point, sparse LDLᵀ of
    the same banded KKT; rows lo = hi are equalities, infinite bounds are dropped):
    (x, or None when not solved; iterations; status). ``cache`` (a dict kept by the
    caller for the same P and A): the solver is set up once and later calls change only
    q and the bounds (the same rows equal, the same bounds finite), saving the set-up.
    """
    import clarabel
    import scipy.sparse as sp
    eq = lo == hi
    up, dn = ~eq & np.isfinite(hi), ~eq & np.isfinite(lo)
    b = np.concatenate([lo[eq], hi[up], -lo[dn]])
    pattern = np.concatenate([eq, up, dn])
    old = cache.get('solver') if cache is not None else None
    if old is not None and np.array_equal(cache['pattern'], pattern):  # type: ignore[index]
        solver = old
        solver.update(q=q, b=b)
    else:
        a_csr = sp.csr_matrix(a_mat)
        mat = sp.vstack([a_csr[eq], a_csr[up], -a_csr[dn]], format='csc')
        cones = [clarabel.ZeroConeT(int(eq.sum())),
                 clarabel.NonnegativeConeT(int(up.sum() + dn.sum()))]
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = max(1e-5 * tol, 1e-12)
        # no cones to decompose, no infinite bounds left: skip both passes; refinement
        # steps cost a solve each and did not change δ beyond 1e-11 A
        st.presolve_enable = st.chordal_decomposition_enable = False
        st.iterative_refinement_enable = False
        solver = clarabel.DefaultSolver(sp.csc_matrix(p_mat), q, mat, b, cones, st)
        if cache is not None:
            cache['solver'], cache['pattern'] = solver, pattern
    sol = solver.solve()
    status = f'interior point: {sol.status}'
    x = np.asarray(sol.x, float)
    solved = str(sol.status) in ('Solved', 'AlmostSolved')
    return (x if solved and np.all(np.isfinite(x)) else None), int(sol.iterations), status
