"""MIMO norm-optimal ILC on coupled joints, O(N·n³) by the Riccati two-pass form.

For a ``ilc_model.mimo_model.MimoModel`` ξ_n+1 = A ξ_n + B δ_n, z_n = C ξ_n + D δ_n
(ξ_0 = 0, z = P δ, all joints at once), the last trial's error e (p, N) [m] and
feed-forward u (m, N) [A], minimise over δ = Δu_k+1 − Δu_k

    J(δ) = Σ_n (e_n − z_n)ᵀ Q (e_n − z_n) + δ_nᵀ S δ_n + (u_n + δ_n)ᵀ R (u_n + δ_n),

Q, S, R diagonal: one weight per joint. Dynamic programming with V_n(ξ) = ξᵀP_nξ +
2 p_nᵀξ (P_N = 0, p_N = 0); H_n = DᵀQD + S + R + BᵀP_n+1B, G_n = CᵀQD + AᵀP_n+1B,
K_n = H_n⁻¹G_nᵀ:

    P_n = CᵀQC + AᵀP_n+1A − G_n H_n⁻¹ G_nᵀ                     (data-free, cached)
    p_n = (A − BK_n)ᵀ p_n+1 − CᵀQe_n + K_nᵀ(DᵀQe_n − Ru_n)     (backward, costate)
    k_n = H_n⁻¹(Ru_n − DᵀQe_n + Bᵀp_n+1)
    δ_n = −K_n ξ_n − k_n,  ξ_n+1 = A ξ_n + B δ_n                (forward).

The gains depend on the model, the weights and N only: computed once per N, backwards
until P_n stops changing (64 ulp, relative, for 20 steps), the stationary gain copied to
the head. Per update each pass is one n × n matrix-vector product per sample. The cross
terms of the coupling enter A and B; a decoupled (block-diagonal) model gives exactly the
per-joint ``norm_optimal`` solutions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ilc_model.mimo_model import MimoModel

from ilc_model.design_model import DesignModel

from .base import LearningLaw, check_number

__all__ = ['MimoNormOptimalSettings', 'MimoRiccati', 'MimoNormOptimalILC']

_CONVERGED = 64 * float(np.finfo(float).eps)
_CONFIRM = 20


@dataclass(frozen=True)
class MimoNormOptimalSettings:
    """Weights of the MIMO norm-optimal cost (per sample); ``MimoNormOptimalILC``'s
    per-joint factors scale them joint by joint (Q_jj = error_weight · scale_j).

    Attributes
    ----------
    error_weight : Q [1/m²], > 0; change_weight : S [1/A²], > 0;
    input_weight : R [1/A²], >= 0 (as ``NormOptimalSettings``).
    """

    error_weight: float = 1e10
    change_weight: float = 1.0
    input_weight: float = 0.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'error_weight', self.error_weight, 0.0, low_inclusive=False)
        check_number(owner, 'change_weight', self.change_weight, 0.0, low_inclusive=False)
        check_number(owner, 'input_weight', self.input_weight, 0.0)


def _weights(w: float | Sequence[float], size: int, name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(w, dtype=float), (size,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ValueError(f'{name} must be finite and >= 0 per joint, got {arr.tolist()}')
    return arr


class MimoRiccati:
    """The data-free gains of one model and weights (Q (p,), S (m,), R (m,) diagonals),
    per horizon N (cached); ``solve(e, u) -> δ``.
    """

    def __init__(self, model: MimoModel, q: Any, s: Any, r: Any,
                 max_tail: int = 1_000_000) -> None:
        self.model = model
        self.q = _weights(q, model.n_outputs, 'Q')
        self.s = _weights(s, model.n_inputs, 'S')
        self.r = _weights(r, model.n_inputs, 'R')
        if np.any(self.q == 0.0) or np.any(self.s == 0.0):
            raise ValueError('Q and S must be > 0 per joint')
        self.max_tail = int(max_tail)
        self._tail: tuple[np.ndarray, np.ndarray] | None = None
        self._stationary = False
        self._by_n: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _riccati_tail(self) -> tuple[np.ndarray, np.ndarray]:
        """K_n (M, m, n) and H_n⁻¹ (M, m, m), row i = sample N−1−i, until stationary."""
        if self._tail is not None:
            return self._tail
        a, b, c, d = self.model.a, self.model.b, self.model.c, self.model.d
        qm = np.diag(self.q)
        n = a.shape[0]
        cqc, cqd = c.T @ qm @ c, c.T @ qm @ d
        h0 = d.T @ qm @ d + np.diag(self.s + self.r)
        p = np.zeros((n, n))
        ks: list[np.ndarray] = []
        hinvs: list[np.ndarray] = []
        calm = 0
        while len(ks) < self.max_tail:
            pb = p @ b
            hinv = np.linalg.inv(h0 + b.T @ pb)
            hinv = 0.5 * (hinv + hinv.T)
            g = cqd + a.T @ pb
            ks.append(hinv @ g.T)
            hinvs.append(hinv)
            p_new = cqc + a.T @ p @ a - g @ hinv @ g.T
            p_new = 0.5 * (p_new + p_new.T)
            change = np.max(np.abs(p_new - p)) / max(np.max(np.abs(p_new)), 1e-300)
            p = p_new
            calm = calm + 1 if change <= _CONVERGED else 0
            if calm >= _CONFIRM:
                break
        self._stationary = calm >= _CONFIRM
        self._tail = (np.array(ks), np.array(hinvs))
        return self._tail

    def gains(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """K_n (N, m, n) and H_n⁻¹ (N, m, m) for a horizon of N samples (cached)."""
        if n_samples in self._by_n:
            return self._by_n[n_samples]
        kt, ht = self._riccati_tail()
        m = kt.shape[0]
        if n_samples > m and not self._stationary:
            raise ValueError(f'the Riccati recursion did not become stationary within '
                             f'{m} samples; N = {n_samples}')
        idx = np.minimum(np.arange(n_samples)[::-1], m - 1)    # sample n ↔ tail N−1−n
        out = (kt[idx], ht[idx])
        if len(self._by_n) > 4:
            self._by_n.clear()
        self._by_n[n_samples] = out
        return out

    def _modes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Eigen-decomposition (λ, V, V⁻¹) of the stationary closed loop A − BK∞, or None
        when V is ill-conditioned (then the head runs as a loop too).
        """
        if '_modes_cache' not in self.__dict__:
            kt, _ = self._riccati_tail()
            acl = self.model.a - self.model.b @ kt[-1]
            lam, vec = np.linalg.eig(acl)
            ok = np.linalg.cond(vec) < 1e6
            self._modes_cache = (lam, vec, np.linalg.inv(vec)) if ok else None
        return self._modes_cache

    def solve(self, e: np.ndarray, u: np.ndarray) -> np.ndarray:
        """δ* (m, N) [A] for the error e (p, N) [m] and the feed-forward u (m, N) [A]:
        the last samples (where P_n is not stationary yet) as loops with their own
        gains, the head with the stationary gains by modal first-order filters.
        """
        a, b, c, d = self.model.a, self.model.b, self.model.c, self.model.d
        n_samples = e.shape[1]
        kt, ht = self._riccati_tail()
        modes = self._modes() if self._stationary else None
        if modes is None:
            kg, hinv = self.gains(n_samples)
            n0 = 0
        else:
            n0 = max(n_samples - kt.shape[0], 0)
            kg, hinv = kt[n_samples - n0 - 1::-1], ht[n_samples - n0 - 1::-1]
        k_inf, h_inf = kt[-1], ht[-1]
        qe = (e * self.q[:, None]).T                          # (N, p): Q e_n
        lin = (u * self.r[:, None]).T - qe @ d                 # (N, m): R u_n − DᵀQ e_n
        # backward: p_n = (A − BK_n)ᵀ p_n+1 − CᵀQe_n + K_nᵀ(DᵀQe_n − Ru_n)
        w = -qe @ c
        p_next = np.empty((n_samples, a.shape[0]))
        kff = np.empty((n_samples, b.shape[1]))
        p = np.zeros(a.shape[0])
        for k in range(n_samples - 1, n0 - 1, -1):
            g = kg[k - n0]
            p_next[k] = p
            kff[k] = hinv[k - n0] @ (lin[k] + b.T @ p)
            p = (a - b @ g).T @ p + w[k] - g.T @ lin[k]
        if n0 > 0 and modes is not None:
            lam, vec, vinv = modes
            # (A − BK∞)ᵀ = V⁻ᵀ Λ Vᵀ: modal coordinates ζ = Vᵀ p, run backwards
            wh = (w[:n0] - lin[:n0] @ k_inf)[::-1]
            z = _first_order(lam, wh @ vec, p @ vec)            # ζ of p_n0−1 .. p_0
            ps = np.real(z @ vinv)[::-1]                          # p_0 .. p_n0−1
            p_next[:n0 - 1] = ps[1:]
            p_next[n0 - 1] = p
            kff[:n0] = (lin[:n0] + p_next[:n0] @ b) @ h_inf.T
        # forward: ξ_n+1 = (A − BK_n) ξ_n − B k_n, δ_n = −K_n ξ_n − k_n
        delta = np.empty_like(kff)
        x = np.zeros(a.shape[0])
        if n0 > 0 and modes is not None:
            lam, vec, vinv = modes
            z = _first_order(lam, -(kff[:n0] @ b.T) @ vinv.T, np.zeros(a.shape[0], complex))
            xs = np.zeros((n0, a.shape[0]))
            xs[1:] = np.real(z[:-1] @ vec.T)
            x = np.real(z[-1] @ vec.T)
            delta[:n0] = -(xs @ k_inf.T) - kff[:n0]
        for k in range(n0, n_samples):
            g = kg[k - n0]
            dl = -(g @ x) - kff[k]
            delta[k] = dl
            x = a @ x + b @ dl
        return delta.T


def _first_order(lam: np.ndarray, x: np.ndarray, z_init: np.ndarray) -> np.ndarray:
    """z_j = λ z_j−1 + x_j per column (mode), z_−1 = z_init: (J, n) complex (C loops:
    ``scipy.signal.lfilter``, imported here so that importing the laws stays cheap).
    """
    from scipy.signal import lfilter
    out = np.empty(x.shape, dtype=complex)
    for i, li in enumerate(lam):
        out[:, i] = lfilter([1.0], [1.0, -li], x[:, i].astype(complex),
                            zi=[li * z_init[i]])[0]
    return out


class MimoNormOptimalILC(LearningLaw):
    """The norm-optimal learner of all joints at once: ``update(delta_u, trial)`` with
    Δu (n_joints, N) [A] and the trial's ``e`` (n_joints, N) [m] (e = r − y), projected
    onto |Δu| <= current_limit_a [A] (per joint or one for all) as the other laws; one
    joint also takes and returns 1-D arrays (a one-joint ``DesignModel`` (LTI) is taken
    as its MimoModel). Per-joint weights: ``joint_error_scale`` / ``joint_change_scale``
    (factors, default 1).
    """

    name = 'mimo_norm_optimal'

    def __init__(self, settings: MimoNormOptimalSettings, model: Any, dt: float,
                 current_limit_a: float | Sequence[float] = math.inf,
                 joint_error_scale: Sequence[float] | float = 1.0,
                 joint_change_scale: Sequence[float] | float = 1.0) -> None:
        super().__init__(dt)
        #: the one-joint DesignModel the law was built from (None for a MimoModel)
        self.siso_model = model if isinstance(model, DesignModel) else None
        model = mimo_law_model(self.name, model, self.dt)
        self.settings, self.model = settings, model
        nj = model.n_inputs
        self.joint_limits_a = joint_limits(current_limit_a, nj)
        self.current_limit_a = float(np.min(self.joint_limits_a))
        q = settings.error_weight * _weights(joint_error_scale, model.n_outputs, 'error scale')
        s = settings.change_weight * _weights(joint_change_scale, nj, 'change scale')
        self.riccati = MimoRiccati(model, q, s, settings.input_weight)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_k+1 (n_joints, N) [A] from Δu_k and trial k's error ``e`` (n_joints, N)."""
        du, e, one = mimo_trial(self.name, self.model, delta_u, trial)
        return joint_limited(self, du + self.riccati.solve(e, du), one)


def mimo_trial(name: str, model: MimoModel, delta_u: np.ndarray,
               trial: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, bool]:
    """Δu_k (n_joints, N) [A], trial k's e (n_joints, N) [m], and whether Δu came as one
    joint's 1-D array; ValueError (naming the law ``name``) for a wrong shape, a missing
    or non-finite e.
    """
    du = np.asarray(delta_u, dtype=float)
    nj = model.n_inputs
    one = du.ndim == 1 and nj == 1
    if one:
        du = du[None, :]
    if du.ndim != 2 or du.shape[0] != nj or du.shape[1] == 0:
        raise ValueError(f'Δu has shape {du.shape}, expected ({nj}, N)')
    if 'e' not in trial:
        raise ValueError(f"trial data has no 'e' signal (needed by the {name} law)")
    e = np.asarray(trial['e'], dtype=float).reshape(model.n_outputs, -1)
    if e.shape[1] != du.shape[1] or not np.all(np.isfinite(e)) \
            or not np.all(np.isfinite(du)):
        raise ValueError(f'trial e has shape {e.shape} (or non-finite values), Δu '
                         f'{du.shape}')
    return du, e, one


def joint_limited(law: Any, new: np.ndarray, one: bool) -> np.ndarray:
    """``new`` (n_joints, N) [A] clipped to ``law.joint_limits_a`` per joint, setting
    ``law.limited_samples`` / ``law.limit_active``; 1-D again when ``one``.
    """
    lim = law.joint_limits_a[:, None]
    law.limited_samples = int(np.count_nonzero(np.abs(new) > lim))
    law.limit_active = law.limited_samples > 0
    if law.limit_active:
        new = np.clip(new, -lim, lim)
    return new[0] if one else new


def mimo_law_model(name: str, model: Any, dt: float) -> MimoModel:
    """``model`` as the MimoModel a MIMO law ``name`` runs on (a one-joint DesignModel
    taken as one; MimoModel.from_siso refuses a time-varying one), checked against the
    trial's sample time ``dt`` [s]; ValueError otherwise.
    """
    if isinstance(model, DesignModel):
        model = MimoModel.from_siso(model)
    if not isinstance(model, MimoModel):
        raise ValueError(f'law {name!r} needs a MimoModel (or an LTI one-joint '
                         f'DesignModel), got {type(model).__name__}')
    model.check_dt(dt)
    return model


def joint_limits(current_limit_a: float | Sequence[float], n_joints: int) -> np.ndarray:
    """The current limit per joint [A] (one value for all, or one each; inf = none);
    ValueError for NaN or a limit <= 0.
    """
    lim = np.broadcast_to(np.asarray(current_limit_a, float), (n_joints,)).copy()
    if np.any(np.isnan(lim)) or np.any(lim <= 0.0):
        raise ValueError(f'current_limit_a must be > 0 A (inf = none), got {lim.tolist()}')
    return lim
