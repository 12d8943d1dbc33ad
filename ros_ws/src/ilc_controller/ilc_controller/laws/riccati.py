"""O(N) solution of the norm-optimal ILC problem by the Riccati two-pass form.

Pure numpy / scipy. For the model ξ_n+1 = A_n ξ_n + B_n δ_n, z_n = C_n ξ_n + D_n δ_n,
ξ_0 = 0 (``model.DesignModel``; z = P δ) and the data e (the last trial's error [m])
and u (its feed-forward [A]), minimise over δ = u_k+1 − u_k

    J(δ) = Σ_n q (e_n − z_n)² + s δ_n² + r (u_n + δ_n)²,

whose minimiser is δ* = (q PᵀP + (s + r) I)⁻¹ (q Pᵀ e − r u), without any N × N
matrix: dynamic programming with V_n(ξ) = ξᵀ P_n ξ + 2 p_nᵀ ξ (P_N = 0, p_N = 0).
With H_n = q D² + s + r + BᵀP_n+1 B, G_n = q Cᵀ D + Aᵀ P_n+1 B:

    backward:  K_n = G_n / H_n,  k_n = (r u_n − q D e_n + Bᵀ p_n+1) / H_n,
               p_n = −q Cᵀ e_n + Aᵀ p_n+1 − G_n k_n,
               P_n = q CᵀC + Aᵀ P_n+1 A − G_n G_nᵀ / H_n;
    forward:   δ_n = −K_n ξ_n − k_n,  ξ_n+1 = A ξ_n + B δ_n.

LTV models run both passes as loops over n (O(N n³); unrolled on scalars for two
states). For an LTI model P_n reaches
the stationary (DARE) solution a few closed-loop time constants before the end; the
gains are exact up to rounding there, so the head (all samples before the last M,
M where P_n stopped changing to 1e-15 relative) runs as LTI filters: convolutions
with their impulse responses (``model.powers_times``, truncated where decayed to
1e-20 of the peak; overlap-add FFT), the costate backwards and each state
component forwards; the tail runs as the exact loop; the two are joined through
the costate / state at the junction. The approximations: |P_n − P_∞| <= 1e-15
relative in the head, the 1e-20 truncation and the FFT's rounding (~1e-15
relative); the package's tests check 1e-9 against the dense solution.
"""

from __future__ import annotations

import numpy as np

from ilc_model.design_model import DesignModel, causal_filter, powers_times

__all__ = ['norm_optimal_step', 'StationaryRiccati']

#: Relative change of P_n that counts as stationary: the round-off floor. Once
#: stationary, P_n flickers by a few ulp (a DC-motor position loop with a PD: 1-2e-15 for
#: ever, so a 1e-15 bound never held 20 steps and the tail ran to ``max_tail``).
_CONVERGED = 64 * float(np.finfo(float).eps)
_CONFIRM = 20        # ... for this many consecutive steps


class StationaryRiccati:
    """The data-independent part of the LTI solution: the exact tail gains and the
    stationary gains and filters (computed once per model and weights).
    """

    def __init__(self, model: DesignModel, q: float, s: float, r: float,
                 max_tail: int = 1_000_000) -> None:
        if model.ltv:
            raise ValueError('StationaryRiccati needs an LTI model')
        a, b, c, d = model.a, model.b, model.c, float(model.d)
        n = model.n_states
        self.q, self.s, self.r = q, s, r
        qx = q * np.outer(c, c)
        nx = q * c * d
        r0 = q * d * d + s + r
        p = np.zeros((n, n))
        ks: list[np.ndarray] = []
        hs: list[float] = []
        gs: list[np.ndarray] = []
        calm = 0
        while len(ks) < max_tail:
            pb = p @ b
            h = r0 + b @ pb
            g = nx + a.T @ pb
            ks.append(g / h)
            hs.append(h)
            gs.append(g)
            p_new = qx + a.T @ p @ a - np.outer(g, g) / h
            p_new = 0.5 * (p_new + p_new.T)
            change = np.max(np.abs(p_new - p)) / max(np.max(np.abs(p_new)), 1e-300)
            p = p_new
            calm = calm + 1 if change <= _CONVERGED else 0
            if calm >= _CONFIRM:
                break
        # tail[i] = gains of sample N−1−i
        self.tail_k = np.array(ks)
        self.tail_h = np.array(hs)
        self.tail_g = np.array(gs)
        self.stationary = calm >= _CONFIRM
        # stationary gains (P_∞ = p)
        pb = p @ b
        self.h = float(r0 + b @ pb)
        self.g = nx + a.T @ pb
        self.k = self.g / self.h
        self.a, self.b, self.c, self.d = a, b, c, d
        # costate head: p_n = Ā p_n+1 + g_e e_n + g_u u_n, output Bᵀ p_n+1 (impulse
        # responses of the stationary filters, truncated where decayed: powers_times)
        a_bar = a.T - np.outer(self.g, b) / self.h
        g_e = -q * c + self.g * (q * d) / self.h
        g_u = -self.g * r / self.h
        self._free_rows = powers_times(a_bar.T, b)            # row m: Bᵀ Āᵐ
        self._h_e = np.concatenate([[0.0], self._free_rows @ g_e])
        self._h_u = np.concatenate([[0.0], self._free_rows @ g_u])
        # state head: ξ_n+1 = A_K ξ_n − B k_n (ξ_0 = 0), one response per component
        a_k = a - np.outer(b, self.k)
        x = powers_times(a_k, -b)                             # row m: A_Kᵐ (−B)
        self._h_x = np.vstack([np.zeros((1, n)), x]).T         # (n, L + 1)

    def solve(self, e: np.ndarray, u: np.ndarray) -> np.ndarray:
        n_samples = e.size
        q, r = self.q, self.r
        a, b, c, d = self.a, self.b, self.c, self.d
        m = min(self.tail_k.shape[0], n_samples)
        n0 = n_samples - m
        if n0 > 0 and not self.stationary:
            raise ValueError('Riccati recursion did not become stationary; use an LTV solve')
        kff = np.empty(n_samples)
        # backward, exact tail n = N−1 .. n0
        p = np.zeros(self.a.shape[0])
        for i in range(m):
            nn = n_samples - 1 - i
            g, h = self.tail_g[i], self.tail_h[i]
            k = (r * u[nn] - q * d * e[nn] + b @ p) / h
            kff[nn] = k
            p = -q * c * e[nn] + a.T @ p - g * k
        if n0 > 0:
            er, ur = e[:n0][::-1], u[:n0][::-1]
            free = np.zeros(n0)
            rows = self._free_rows[:n0]
            free[:rows.shape[0]] = rows @ p                   # Bᵀ Āᵐ p_n0
            btp = (causal_filter(self._h_e, er) + causal_filter(self._h_u, ur) + free)[::-1]
            kff[:n0] = (r * u[:n0] - q * d * e[:n0] + btp) / self.h
        # forward: head by filters (ξ_0 = 0), tail exact
        delta = np.empty(n_samples)
        xi = np.zeros(self.a.shape[0])
        if n0 > 0:
            ext = np.append(kff[:n0], 0.0)
            states = np.array([causal_filter(h, ext) for h in self._h_x])
            delta[:n0] = -(self.k @ states[:, :n0]) - kff[:n0]
            xi = states[:, n0]
        for nn in range(n0, n_samples):
            dl = -(self.tail_k[n_samples - 1 - nn] @ xi) - kff[nn]
            delta[nn] = dl
            xi = a @ xi + b * dl
        return delta


def _solve_ltv(model: DesignModel, e: np.ndarray, u: np.ndarray, q: float, s: float,
               r: float) -> np.ndarray:
    """Both passes as plain-Python loops over the samples on lists of floats: for the
    few states of these models that is several times faster than numpy calls on
    n-vectors (same arithmetic, same rounding order per entry).
    """
    n_samples = e.size
    n = model.n_states
    rn = range(n)
    a_l = model.a.tolist()
    b_l = model.b.tolist()
    c_l = model.c.tolist()
    d_l = model.d.tolist()
    e_l = e.tolist()
    u_l = u.tolist()
    pm = [[0.0] * n for _ in rn]
    p = [0.0] * n
    kgain: list[list[float]] = [[]] * n_samples
    kff = [0.0] * n_samples
    base = s + r
    for nn in range(n_samples - 1, -1, -1):
        an, bn, cn, dn, en = a_l[nn], b_l[nn], c_l[nn], d_l[nn], e_l[nn]
        pb = [sum(pm[i][j] * bn[j] for j in rn) for i in rn]
        h = q * dn * dn + base + sum(bn[i] * pb[i] for i in rn)
        # g = q c d + Aᵀ P B;  pa = P A (for Aᵀ P A)
        g = [q * cn[i] * dn + sum(an[j][i] * pb[j] for j in rn) for i in rn]
        k = (r * u_l[nn] - q * dn * en + sum(bn[i] * p[i] for i in rn)) / h
        kgain[nn] = [gi / h for gi in g]
        kff[nn] = k
        p = [-q * cn[i] * en + sum(an[j][i] * p[j] for j in rn) - g[i] * k for i in rn]
        pa = [[sum(pm[i][m] * an[m][j] for m in rn) for j in rn] for i in rn]
        pm = [[q * cn[i] * cn[j] + sum(an[m][i] * pa[m][j] for m in rn) - g[i] * g[j] / h
               for j in rn] for i in rn]
    delta = [0.0] * n_samples
    xi = [0.0] * n
    for nn in range(n_samples):
        kg = kgain[nn]
        dl = -sum(kg[i] * xi[i] for i in rn) - kff[nn]
        delta[nn] = dl
        an, bn = a_l[nn], b_l[nn]
        xi = [sum(an[i][j] * xi[j] for j in rn) + bn[i] * dl for i in rn]
    return np.array(delta)


def _solve_ltv2(model: DesignModel, e: np.ndarray, u: np.ndarray, q: float, s: float,
                r: float) -> np.ndarray:
    """``_solve_ltv`` unrolled for two states (the rigid loop): the same formulas on
    scalars, P = [[p00, p01], [p01, p11]] kept symmetric.
    """
    n_samples = e.size
    a_l = model.a.reshape(n_samples, 4).tolist()
    b_l = model.b.tolist()
    c_l = model.c.tolist()
    d_l = model.d.tolist()
    e_l = e.tolist()
    u_l = u.tolist()
    p00 = p01 = p11 = 0.0
    l0 = l1 = 0.0
    k0s = [0.0] * n_samples
    k1s = [0.0] * n_samples
    kff = [0.0] * n_samples
    base = s + r
    for nn in range(n_samples - 1, -1, -1):
        a00, a01, a10, a11 = a_l[nn]
        b0, b1 = b_l[nn]
        c0, c1 = c_l[nn]
        dn = d_l[nn]
        en = e_l[nn]
        pb0 = p00 * b0 + p01 * b1
        pb1 = p01 * b0 + p11 * b1
        h = q * dn * dn + base + b0 * pb0 + b1 * pb1
        qd = q * dn
        g0 = qd * c0 + a00 * pb0 + a10 * pb1
        g1 = qd * c1 + a01 * pb0 + a11 * pb1
        k = (r * u_l[nn] - qd * en + b0 * l0 + b1 * l1) / h
        k0s[nn] = g0 / h
        k1s[nn] = g1 / h
        kff[nn] = k
        qe = q * en
        l0, l1 = (-qe * c0 + a00 * l0 + a10 * l1 - g0 * k,
                  -qe * c1 + a01 * l0 + a11 * l1 - g1 * k)
        # P A
        pa00 = p00 * a00 + p01 * a10
        pa01 = p00 * a01 + p01 * a11
        pa10 = p01 * a00 + p11 * a10
        pa11 = p01 * a01 + p11 * a11
        p00, p01, p11 = (q * c0 * c0 + a00 * pa00 + a10 * pa10 - g0 * g0 / h,
                         q * c0 * c1 + a00 * pa01 + a10 * pa11 - g0 * g1 / h,
                         q * c1 * c1 + a01 * pa01 + a11 * pa11 - g1 * g1 / h)
    delta = [0.0] * n_samples
    x0 = x1 = 0.0
    for nn in range(n_samples):
        dl = -(k0s[nn] * x0 + k1s[nn] * x1) - kff[nn]
        delta[nn] = dl
        a00, a01, a10, a11 = a_l[nn]
        b0, b1 = b_l[nn]
        x0, x1 = a00 * x0 + a01 * x1 + b0 * dl, a10 * x0 + a11 * x1 + b1 * dl
    return np.array(delta)


def norm_optimal_step(model: DesignModel, e: np.ndarray, u: np.ndarray, q: float, s: float,
                      r: float = 0.0, stationary: StationaryRiccati | None = None) -> np.ndarray:
    """δ* = argmin Σ q (e − Pδ)² + s δ² + r (u + δ)² in O(N) (module docstring).

    e : the last trial's error [m]; u : its feed-forward [A] (only used when r > 0);
    q [1/m²] > 0, s [1/A²] > 0, r [1/A²] >= 0; ``stationary``: the precomputed LTI
    part (built here when None).
    """
    e = np.asarray(e, dtype=float)
    u = np.asarray(u, dtype=float)
    model.check_samples(e.size)
    if model.ltv:
        solve = _solve_ltv2 if model.n_states == 2 else _solve_ltv
        return solve(model, e, u, q, s, r)
    st = stationary if stationary is not None else StationaryRiccati(model, q, s, r)
    return st.solve(e, u)
