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
(N, n), D: (N,)). The slider's models with its PD are built in ``pd_loop``, a user's in
``model_file``; ``ModelSource`` gives a law the model of each trial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

__all__ = ['DesignModel', 'powers_times', 'causal_filter', 'ModelSource', 'FixedModel',
           'power_iteration_norm']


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


def power_iteration_norm(forward: Any, adjoint: Any, shape: tuple[int, ...],
                         iterations: int = 60, seed: int = 0) -> float:
    """Largest singular value of the map ``forward`` (adjoint ``adjoint``) on inputs of
    ``shape``, by power iteration on PᵀP from a seeded random start; an estimate from
    below.
    """
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(shape)
    x /= np.linalg.norm(x)
    sigma2 = 0.0
    for _ in range(int(iterations)):
        w = adjoint(forward(x))
        sigma2 = float(np.linalg.norm(w))
        if sigma2 == 0.0:
            return 0.0
        x = w / sigma2
    return math.sqrt(sigma2)


def causal_filter(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y[n] = Σ_j h[n − j] x[j], first len(x) samples: FFT convolution, O(N log N).

    numpy's FFT, not ``scipy.signal``: importing scipy.signal costs seconds of CPU,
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
        return power_iteration_norm(self.forward, self.adjoint, (int(n),), iterations, seed)

    def lifted(self, n: int) -> np.ndarray:
        """Dense P (n × n) for tests and short-horizon analysis only."""
        n = int(n)
        p = np.empty((n, n))
        eye = np.eye(n)
        for j in range(n):
            p[:, j] = self.forward(eye[:, j])
        return p


class ModelSource:
    """Gives the design model for a trial: ``model_for(trial, n)``."""

    ltv = False

    def model_for(self, trial: Mapping[str, np.ndarray], n: int) -> Any:  # pragma: no cover
        raise NotImplementedError

    def check_dt(self, dt: float) -> None:  # pragma: no cover
        """Raise ValueError when the trial's sample time differs from the model's."""
        raise NotImplementedError


class FixedModel(ModelSource):
    """The same (LTI or LTV) model for every trial."""

    def __init__(self, model: Any) -> None:
        self.model = model
        self.ltv = bool(model.ltv)

    def model_for(self, trial: Mapping[str, np.ndarray], n: int) -> Any:
        self.model.check_samples(n)
        return self.model

    def check_dt(self, dt: float) -> None:
        self.model.check_dt(dt)
