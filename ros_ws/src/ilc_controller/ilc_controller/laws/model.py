"""Discrete design models of the closed loop for the model-based learning laws.

Pure numpy / scipy (no rclpy). The model maps the feed-forward current Δu [A]
(added to the feedback at the plant input) to the slider position y [m]:

    ξ_n+1 = A_n ξ_n + B_n Δu_n,   y_n = C_n ξ_n + D_n Δu_n,   ξ_0 = 0,

so the lifted map P (N × N, lower triangular) has P[n, j] = C_n A_n−1 … A_j+1 B_j
(n > j) and P[j, j] = D_j; a trial's error changes by e_k+1 − e_k = −P(Δu_k+1 − Δu_k).
Nothing here ever builds P: ``forward`` and ``adjoint`` (Pᵀ, the model run
backwards in time) are O(N): LTV as loops over the samples, LTI as a convolution
with the impulse response truncated where it has decayed to 1e-20 of its peak
(overlap-add FFT; a transfer-function filter of the 6-state flexible loop was
1.5e-8 off the state-space recursion, this is ~1e-15).

A model is LTI (A: (n, n), B, C: (n,), D: scalar) or LTV (A: (N, n, n), B, C:
(N, n), D: (N,)). ``closed_loop_lti`` builds the LTI model of a ``LinearFrictionPlant``
with the PD closed in the nodes' sample order (``convergence.sampled_closed_loop``,
Coulomb friction left out); ``closed_loop_ltv`` the one linearised along a trial's
measured velocity v_n: the Coulomb force −dc·tanh(slope·v) becomes the damping
dc·slope·sech²(slope·v_n) [N·s/m] on the relative velocity, held over sample n
(ZOH on a grid of damping levels, interpolated per sample: ``FrictionLinearisation``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import ModelSource

_LEVELS = 1025        # damping levels of the LTV discretisation grid

__all__ = ['DesignModel', 'powers_times', 'causal_filter', 'closed_loop_lti', 'closed_loop_ltv',
           'FrictionLinearisation', 'friction_damping']


def powers_times(a: np.ndarray, x: np.ndarray, tol: float = 1e-20,
                 max_len: int = 2_000_000) -> np.ndarray:
    """Rows aᵐ x for m = 0, 1, … until they have decayed below ``tol`` × their peak
    for 50 consecutive m (the truncation of an impulse response; exact up to that
    tolerance for a stable a). Raises ValueError when they do not decay within
    ``max_len`` (a not stable, or too slow).
    """
    a = np.asarray(a, dtype=float)
    x = np.asarray(x, dtype=float).copy()
    rows = [x]
    peak = float(np.max(np.abs(x)))
    if peak == 0.0:
        return np.zeros((1, x.size))
    calm = 0
    while calm < 50:
        if len(rows) >= max_len:
            raise ValueError(f'impulse response does not decay within {max_len} samples '
                             '(closed loop not stable, or too slow)')
        x = a @ x
        rows.append(x)
        size = float(np.max(np.abs(x)))
        if not math.isfinite(size):
            raise ValueError('impulse response diverges: the closed loop is not stable')
        peak = max(peak, size)
        calm = calm + 1 if size <= tol * peak else 0
    return np.array(rows)


def causal_filter(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y[n] = Σ_j h[n − j] x[j], first len(x) samples: FFT convolution, O(N log N).

    numpy's FFT, not ``scipy.signal``: importing scipy.signal costs 2.3 s of CPU here,
    which the orchestrator's design check (and every process start beside it) would wait for.
    """
    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.any(x):
        return np.zeros_like(x)
    h = np.asarray(h, dtype=float)[: x.size]
    if h.size == 1:
        return h[0] * x
    n_fft = 1 << (x.size + h.size - 2).bit_length()  # a power of two >= the full length
    y = np.fft.irfft(np.fft.rfft(x, n_fft) * np.fft.rfft(h, n_fft), n_fft)
    return y[: x.size]


@dataclass(frozen=True, eq=False)
class DesignModel:
    """SISO discrete closed-loop model Δu [A] → y [m] (see the module docstring).

    Attributes
    ----------
    a, b, c, d : LTI (a (n, n), b (n,), c (n,), d float) or LTV (leading axis N).
    dt : sample time [s].
    name : where it came from (text, for messages).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: Any
    dt: float
    name: str = 'model'

    def __post_init__(self) -> None:
        a = np.asarray(self.a, dtype=float)
        ltv = a.ndim == 3
        n = a.shape[-1]
        if a.ndim not in (2, 3) or a.shape[-2] != n or n < 1:
            raise ValueError(f'{self.name}: A must be (n, n) or (N, n, n), got shape {a.shape}')
        lead = a.shape[:1] if ltv else ()
        want = {'b': lead + (n,), 'c': lead + (n,), 'd': lead}
        arrays = {'a': a}
        for key, shape in want.items():
            arr = np.asarray(getattr(self, key), dtype=float)
            if arr.shape != shape:
                try:
                    arr = arr.reshape(shape)
                except ValueError:
                    raise ValueError(f'{self.name}: {key.upper()} must have shape {shape} '
                                     f'(SISO, {n} states), got {arr.shape}') from None
            arrays[key] = arr
        for key, arr in arrays.items():
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{self.name}: {key.upper()} has non-finite entries')
        if not (isinstance(self.dt, (int, float, np.floating)) and math.isfinite(self.dt)
                and self.dt > 0.0):
            raise ValueError(f'{self.name}: dt must be finite and > 0, got {self.dt!r}')
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, 'dt', float(self.dt))

    @property
    def ltv(self) -> bool:
        """True for a time-varying model (one A, B, C, D per sample)."""
        return self.a.ndim == 3

    @property
    def n_states(self) -> int:
        return int(self.a.shape[-1])

    def check_samples(self, n: int) -> None:
        """Raise ValueError unless the model can run a trial of ``n`` samples."""
        if self.ltv and self.a.shape[0] != n:
            raise ValueError(f'{self.name}: LTV model has {self.a.shape[0]} samples, the trial {n}')

    def check_dt(self, dt: float) -> None:
        """Raise ValueError when the trial's sample time differs from the model's."""
        if abs(float(dt) - self.dt) > 1e-9 * self.dt:
            raise ValueError(f'{self.name}: model sample time {self.dt!r} s differs from the '
                             f'trial sample time {float(dt)!r} s')

    def stable(self) -> bool:
        """All eigenvalues of the LTI A strictly inside the unit circle (LTV: of every A_n)."""
        eig = np.linalg.eigvals(self.a)
        return bool(np.all(np.abs(eig) < 1.0))

    def impulse_response(self) -> np.ndarray:
        """LTI Markov parameters h_0 = D, h_i = C A^(i−1) B, truncated where they have
        decayed to 1e-20 of their peak (``powers_times``; cached).
        """
        if self.ltv:
            raise ValueError('an impulse response needs an LTI model')
        cached = self.__dict__.get('_h')
        if cached is None:
            cached = np.concatenate([[float(self.d)], powers_times(self.a, self.b) @ self.c])
            object.__setattr__(self, '_h', cached)
        return cached

    def markov(self, n: int) -> np.ndarray:
        """h_0 .. h_n−1 (zeros past the truncation)."""
        h = self.impulse_response()
        out = np.zeros(int(n))
        m = min(int(n), h.size)
        out[:m] = h[:m]
        return out

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) in powers of z (descending) of the LTI model."""
        if self.ltv:
            raise ValueError('a transfer function needs an LTI model')
        import scipy.signal
        num, den = scipy.signal.ss2tf(self.a, self.b[:, None], self.c[None, :],
                                      np.array([[self.d]]))
        return np.asarray(num[0], float), np.asarray(den, float)

    def frequency_response(self, freqs_hz: np.ndarray) -> np.ndarray:
        """P(e^{jωdt}) at ``freqs_hz`` [Hz] (LTI), in m/A."""
        if self.ltv:
            raise ValueError('a frequency response needs an LTI model')
        z = np.exp(2j * np.pi * np.asarray(freqs_hz, float) * self.dt)
        n = self.n_states
        mats = z[:, None, None] * np.eye(n)[None] - self.a[None]
        b = np.broadcast_to(self.b.astype(complex), (z.size, n))
        x = np.linalg.solve(mats, b[..., None])[..., 0]
        return x @ self.c + self.d

    def hinf_norm(self, points: int = 4000) -> float:
        """max_ω |P(e^{jω dt})| on a dense grid to Nyquist (LTI) [m/A]; an upper bound
        of ‖P‖₂ on any horizon (up to the grid).
        """
        f = np.unique(np.concatenate([np.linspace(0.0, 0.5 / self.dt, points),
                                      np.logspace(-3, math.log10(0.5 / self.dt), points)]))
        return float(np.max(np.abs(self.frequency_response(f))))

    # ---------------------------------------------------------------- O(N) maps
    def forward(self, u: np.ndarray) -> np.ndarray:
        """Y = P u [m] for the input u [A] (zero initial state)."""
        u = np.asarray(u, dtype=float)
        self.check_samples(u.size)
        if not self.ltv:
            return causal_filter(self.impulse_response(), u)
        a, b, c, d = self.a, self.b, self.c, self.d
        x = np.zeros(self.n_states)
        y = np.empty(u.size)
        for n in range(u.size):
            y[n] = c[n] @ x + d[n] * u[n]
            x = a[n] @ x + b[n] * u[n]
        return y

    def adjoint(self, e: np.ndarray) -> np.ndarray:
        """Pᵀ e: the model run backwards in time, λ_n = A_nᵀ λ_n+1 + C_nᵀ e_n (λ_N = 0),
        (Pᵀe)_n = D_n e_n + B_nᵀ λ_n+1.
        """
        e = np.asarray(e, dtype=float)
        self.check_samples(e.size)
        if not self.ltv:
            return causal_filter(self.impulse_response(), e[::-1])[::-1].copy()
        a, b, c, d = self.a, self.b, self.c, self.d
        lam = np.zeros(self.n_states)
        out = np.empty(e.size)
        for n in range(e.size - 1, -1, -1):
            out[n] = d[n] * e[n] + b[n] @ lam
            lam = a[n].T @ lam + c[n] * e[n]
        return out

    def operator_norm(self, n: int, iterations: int = 60, seed: int = 0) -> float:
        """Largest singular value of P on n samples, by power iteration on PᵀP
        (``forward``/``adjoint``, O(N) each) [m/A]; an estimate from below.
        """
        rng = np.random.default_rng(seed)
        x = rng.standard_normal(int(n))
        x /= np.linalg.norm(x)
        sigma2 = 0.0
        for _ in range(int(iterations)):
            w = self.adjoint(self.forward(x))
            sigma2 = float(np.linalg.norm(w))
            if sigma2 == 0.0:
                return 0.0
            x = w / sigma2
        return math.sqrt(sigma2)

    def lifted(self, n: int) -> np.ndarray:
        """Dense P (n × n) for tests and short-horizon analysis only."""
        n = int(n)
        p = np.empty((n, n))
        eye = np.eye(n)
        for j in range(n):
            p[:, j] = self.forward(eye[:, j])
        return p


def _zoh(a_cont: np.ndarray, b_cont: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of (a, b) over dt; batched over a leading axis of ``a_cont``."""
    n = a_cont.shape[-1]
    lead = a_cont.shape[:-2]
    aug = np.zeros(lead + (n + 1, n + 1))
    aug[..., :n, :n] = a_cont
    aug[..., :n, n] = b_cont
    import scipy.linalg
    e = scipy.linalg.expm(aug * dt)
    return e[..., :n, :n], e[..., :n, n]


def _pd_row(plant: Any, pd_kp: float, pd_kd: float) -> np.ndarray:
    for name, g in (('pd_kp', pd_kp), ('pd_kd', pd_kd)):
        if not (math.isfinite(g) and g >= 0.0):
            raise ValueError(f'{name} must be finite and >= 0, got {g!r}')
    return pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)


def closed_loop_lti(plant: Any, dt: float, pd_kp: float, pd_kd: float) -> DesignModel:
    """LTI model Δu → y of a ``LinearFrictionPlant``'s linear part with the PD
    u_fb = Kp (r − y) + Kd (ṙ − v) closed in the nodes' sample order.
    """
    from ..convergence import sampled_closed_loop
    loop = sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    return DesignModel(loop.a_cl, loop.gamma_i, loop.c_y, 0.0, dt,
                       name=f'{getattr(plant, "name", "plant")} LTI closed loop')


def friction_damping(plant: Any, v: np.ndarray) -> np.ndarray:
    """Slope of the Coulomb force, dc·slope·sech²(slope·v) [N·s/m], at velocities v [m/s]."""
    dc = float(plant.coulomb_friction_n)
    slope = float(plant.coulomb_slope_s_per_m)
    x = np.minimum(np.abs(slope * np.asarray(v, float)), 350.0)   # cosh(350)² < inf
    return dc * slope / np.cosh(x) ** 2


class FrictionLinearisation(ModelSource):
    """A ``base.ModelSource``: Builds the LTV closed-loop model of a ``LinearFrictionPlant``
    along a trial's velocities (see ``closed_loop_ltv``). The ZOH of the linearised A is computed
    once, at construction, on a uniform grid of 1025 damping levels from 0 to
    dc·slope (the two ends: moving fast and at rest, exact); per trial each sample's
    Φ, Γ are interpolated linearly between the two neighbouring levels (Table-1
    rigid and flexible plants: relative error of Φ, Γ < 4e-7), O(N).
    """

    def __init__(self, plant: Any, dt: float, pd_kp: float, pd_kd: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.plant, self.dt = plant, float(dt)
        self.k = _pd_row(plant, pd_kp, pd_kd)
        a = np.asarray(plant.a, float)
        bf = np.asarray(plant.b_f, float)
        cv = np.asarray(plant.c_v, float)
        bi = np.asarray(plant.b_i, float)
        top = float(plant.coulomb_friction_n) * float(plant.coulomb_slope_s_per_m)
        self.grid = np.linspace(0.0, top, _LEVELS) if top > 0.0 else np.zeros(1)
        phi, gam = _zoh(a[None] - self.grid[:, None, None] * np.outer(bf, cv)[None],
                        np.broadcast_to(bi, (self.grid.size, a.shape[0])), dt)
        self._a_cl = phi - gam[:, :, None] * self.k[None, None, :]
        self._gam = gam
        self._c_y = np.asarray(plant.c_y, float)
        self.name = f'{getattr(plant, "name", "plant")} LTV closed loop'

    ltv = True

    def model_for(self, trial: Any, n: int) -> DesignModel:
        """The model along the trial's measured velocity ``trial['v']`` [m/s]."""
        if 'v' not in trial:
            raise ValueError(f"trial data has no 'v' signal (the {self.name} is linearised "
                             f"along it); keys: {sorted(trial)}")
        v = np.asarray(trial['v'], dtype=float)
        if v.shape != (n,):
            raise ValueError(f"trial 'v' has shape {v.shape}, Δu has {n} samples")
        return self.model(v)

    def check_dt(self, dt: float) -> None:
        if abs(float(dt) - self.dt) > 1e-9 * self.dt:
            raise ValueError(f'{self.name}: model sample time {self.dt!r} s differs from the '
                             f'trial sample time {float(dt)!r} s')

    def model(self, v: np.ndarray) -> DesignModel:
        """The LTV model linearised along the velocities v_n [m/s] of a trial."""
        v = np.asarray(v, dtype=float)
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError('v must be a non-empty finite 1-D array of velocities [m/s]')
        n = v.size
        c = np.broadcast_to(self._c_y, (n, self._c_y.size))
        if self.grid.size == 1:
            return DesignModel(np.broadcast_to(self._a_cl[0], (n,) + self._a_cl.shape[1:]),
                               np.broadcast_to(self._gam[0], (n, self._gam.shape[1])), c,
                               np.zeros(n), self.dt, name=self.name)
        pos = friction_damping(self.plant, v) / self.grid[-1] * (self.grid.size - 1)
        idx = np.minimum(pos.astype(np.int64), self.grid.size - 2)
        w = pos - idx
        a_cl = self._a_cl[idx] * (1.0 - w)[:, None, None] + self._a_cl[idx + 1] * w[:, None, None]
        gam = self._gam[idx] * (1.0 - w)[:, None] + self._gam[idx + 1] * w[:, None]
        return DesignModel(a_cl, gam, c, np.zeros(n), self.dt, name=self.name)


def closed_loop_ltv(plant: Any, dt: float, pd_kp: float, pd_kd: float,
                    v: np.ndarray) -> DesignModel:
    """LTV model Δu → y linearised along the measured velocities v_n [m/s] of a trial:
    per sample the continuous A − friction_damping(v_n)·b_f c_v, ZOH over dt, and the
    PD closed as in ``closed_loop_lti`` (one-off; ``FrictionLinearisation`` reuses
    the discretisation grid over trials).
    """
    return FrictionLinearisation(plant, dt, pd_kp, pd_kd).model(v)
