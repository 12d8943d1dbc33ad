"""Delay (relative degree) and zeros of an LTI ``DesignModel``, from its state space.

Pure numpy / scipy.linalg (no rclpy, no scipy.signal). A SISO model
P(z) = D + C (zI − A)⁻¹ B with n states has the Markov parameters h_0 = D,
h_i = C A^(i−1) B; its delay r [samples] (the relative degree) is the index of the
first one that is not zero, and

    P(z) = h_r Π_{i=1}^{n−r} (z − z_i) / Π_{j=1}^{n} (z − p_j),

p_j the eigenvalues of A and z_i the n − r finite invariant zeros (with the
decoupling zeros of a non-minimal realisation, which cancel poles). A zero AT the
origin is one of them: it is not round-off, and it is what a transfer-function
numerator such as [b1, 0] (a one-sample delay with no other zero) carries; the
delay is read from h_i, never from trailing coefficients of a polynomial.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['MARKOV_RTOL', 'relative_degree', 'invariant_zeros', 'ZerosPoles', 'zeros_poles']

#: h_i counts as zero when |h_i| <= MARKOV_RTOL · |C| |A|^(i−1) |B| (see ``relative_degree``).
MARKOV_RTOL = 1e-9


def relative_degree(model: Any, rtol: float = MARKOV_RTOL) -> tuple[int, float]:
    """(r, h_r): the delay r [samples] of an LTI ``DesignModel`` and its first
    non-zero Markov parameter h_r [output unit / input unit] (the high-frequency gain).

    Computed as h_i = C x_i (x_1 = B, x_i = A x_(i−1)), h_i carries a round-off of at
    most ~ i·n·eps·s_i with s_i = |C| |A|^(i−1) |B| (elementwise absolute values: the
    standard error bound of these products), so h_i counts as zero when
    |h_i| <= ``rtol`` · s_i; h_0 = D when |D| <= ``rtol`` · |C| |B|. The default 1e-9
    is ~1e5 above that round-off; for a realisation whose products do not cancel (a
    ZOH of a chain of integrators) s_i = |h_i| and any h_i ≠ 0 counts. A ratio below
    ``rtol`` is read as a zero at infinity (one more sample of delay; ``zeros_poles``
    then checks the factorisation). Only h_0 … h_n are needed (Cayley–Hamilton): all
    of them zero means P = 0, a ValueError.
    """
    if model.ltv:
        raise ValueError(f'{model.name}: the delay of an LTV model is not defined here')
    a, b, c = model.a, model.b, model.c
    d = float(model.d)
    abs_a, abs_c = np.abs(a), np.abs(c)
    bound = np.abs(b)                       # |A|^(i−1) |B|
    if abs(d) > rtol * float(abs_c @ bound):
        return 0, d
    x = b.copy()
    for i in range(1, model.n_states + 1):
        h = float(c @ x)
        if abs(h) > rtol * float(abs_c @ bound):
            return i, h
        x, bound = a @ x, abs_a @ bound
    raise ValueError(f'{model.name}: the model has zero gain (all Markov parameters '
                     'h_0 … h_n are zero): it cannot be inverted')


def invariant_zeros(model: Any, delay: int) -> np.ndarray:
    """The n − ``delay`` finite zeros of the LTI model (complex, conjugate pairs):
    the generalised eigenvalues of the Rosenbrock pencil
    ([[A, B], [C, D]], [[I, 0], [0, 0]]), the n − r smallest in modulus. The other
    r + 1 are infinite; LAPACK returns them as inf or, perturbed by round-off, as
    values of size ~eps^(−1/(r+1)) (> 1e5), far above any finite zero of a sampled
    plant, so taking the smallest n − r is robust where a threshold is not.
    """
    import scipy.linalg
    n = model.n_states
    m = n - int(delay)
    if m <= 0:
        return np.zeros(0, complex)
    pencil = np.zeros((n + 1, n + 1))
    pencil[:n, :n] = model.a
    pencil[:n, n] = model.b
    pencil[n, :n] = model.c
    pencil[n, n] = float(model.d)
    mass = np.zeros((n + 1, n + 1))
    mass[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(pencil, mass, right=False, homogeneous_eigvals=True)
    with np.errstate(divide='ignore', invalid='ignore'):
        size = np.where(np.abs(beta) > 0.0, np.abs(alpha) / np.abs(beta), np.inf)
    keep = np.argsort(size, kind='stable')[:m]
    if not np.all(np.isfinite(size[keep])):
        raise ValueError(f'{model.name}: fewer than {m} finite zeros: the pencil is singular')
    return np.asarray(alpha[keep] / beta[keep], complex)


class ZerosPoles:
    """P(z) = gain · Π(z − zeros) / Π(z − poles) of an LTI model, ``delay`` = #poles − #zeros.

    Attributes: ``delay`` r [samples], ``gain`` h_r, ``zeros`` (n − r,), ``poles`` (n,),
    ``mismatch``: max over the check frequencies of |P_zp − P| / |P| (``zeros_poles``).
    """

    def __init__(self, delay: int, gain: float, zeros: np.ndarray, poles: np.ndarray,
                 mismatch: float = math.nan) -> None:
        self.delay, self.gain = int(delay), float(gain)
        self.zeros, self.poles = np.asarray(zeros, complex), np.asarray(poles, complex)
        self.mismatch = float(mismatch)

    def response(self, z: np.ndarray) -> np.ndarray:
        """P at the complex points ``z``."""
        z = np.asarray(z, complex)[..., None]
        return self.gain * (np.prod(z - self.zeros, axis=-1) / np.prod(z - self.poles, axis=-1))


def zeros_poles(model: Any, rtol: float = MARKOV_RTOL, check_rtol: float = 0.1) -> ZerosPoles:
    """Delay, gain, zeros and poles of an LTI ``DesignModel`` (module docstring), checked
    against the state-space frequency response P on 64 frequencies up to Nyquist:
    ``mismatch`` = max |P_zp − P| / |P| is |1 − P·P_zp⁻¹|, the error an exact inverse
    built on them leaves at gain 1; a ValueError when it exceeds ``check_rtol`` (a
    misread delay or zero: e^{jω} − 1 reaches 2). It is ~1e-13 for the Table-1 loops;
    it grows where |P| is many decades below its peak (a ZOH of a high continuous
    relative degree finely sampled: 3e-3 for 1/(s + 10)⁴ at 10 kHz).
    """
    delay, gain = relative_degree(model, rtol)
    zeros, poles = invariant_zeros(model, delay), np.linalg.eigvals(model.a)
    f = (np.arange(64) + 0.37) / 64.0 * 0.5 / model.dt       # off DC and Nyquist
    want = model.frequency_response(f)
    got = ZerosPoles(delay, gain, zeros, poles).response(np.exp(2j * np.pi * f * model.dt))
    with np.errstate(divide='ignore', invalid='ignore'):
        rel = np.abs(got - want) / np.abs(want)
    worst = int(np.argmax(np.where(np.isnan(rel), np.inf, rel)))
    if not rel[worst] <= check_rtol:
        raise ValueError(f'{model.name}: the zeros/poles factorisation (delay {delay}) is '
                         f'{rel[worst]:.3g} off the frequency response at {f[worst]:.4g} Hz '
                         f'(relative): cannot invert it reliably')
    return ZerosPoles(delay, gain, zeros, poles, float(np.max(rel)))
