"""MIMO inverse-model ILC on coupled joints: Δu_k+1 = Q(Δu_k + γ P⁻¹ e_k), O(N·n²).

P is the coupled model of all joints (``ilc_model.mimo_model.MimoModel``, ξ_n+1 =
A ξ_n + B δ_n, y_n = C ξ_n + D δ_n, ξ_0 = 0), square (one input per output). Its delay
r [samples] is the index of the first Markov parameter H_r (H_0 = D, H_i = C A^(i−1) B)
that is not zero; every joint must have that delay and H_r must be invertible (uniform
relative degree). Then y_n+r = C A^r ξ_n + H_r δ_n, and the exact inverse of
y = P δ is the state recursion

    δ_n = H_r⁻¹ (e_n+r − C A^r ξ_n),   ξ_n+1 = A ξ_n + B δ_n,

a causal filter whose poles are the eigenvalues of A_z = A − B H_r⁻¹ C A^r: the
transmission zeros of P (and r·m zeros at the origin). It is stable only when every
zero lies strictly inside the unit circle (minimum phase): the law refuses a model
with a zero on or outside it (no stable inversion here), naming the zeros. The last r
samples of δ act after the trial: they stay 0 (the minimum-norm solution of the lifted
system). The first r samples of e cannot be changed by any δ.

For the exact model, no Q-filter and γ = 1: e_k+1 = 0 on samples r … N−1. The
zero-phase Butterworth Q-filter of ``ilc.q_filter`` (per joint) bounds the learning
bandwidth: a zero near −1 (the ZOH's sampling zero of a second-order loop) makes the
exact inverse ring at Nyquist, which Q removes. One n × n product per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ilc_model.design_model import DesignModel
from ilc_model.mimo_model import MimoModel

from ..ilc import q_filter
from .base import LearningLaw, check_number
from .inverse import InverseSettings
from .mimo_norm_optimal import joint_limited, joint_limits, mimo_law_model, mimo_trial

__all__ = ['MimoInverseSettings', 'MimoInverse', 'MimoInverseILC']

#: H_i counts as zero when max|H_i| <= this · max(|C| |A|^(i−1) |B|) (as ``zeros.MARKOV_RTOL``).
_MARKOV_RTOL = 1e-9
#: A zero counts as on the unit circle when 1 − |z| <= this.
_UNIT_CIRCLE_TOL = 1e-9


@dataclass(frozen=True)
class MimoInverseSettings:
    """Attributes
    ----------
    gain : learning gain γ in (0, 2) (1 = the full inverse step).
    q_cutoff_hz : zero-phase Butterworth Q-filter cut-off [Hz] per joint (0 = none;
        below Nyquist).
    q_order : Butterworth order of one Q pass (>= 1).
    (The defaults are the one-joint ``inverse`` law's.)
    """

    gain: float = InverseSettings.gain
    q_cutoff_hz: float = InverseSettings.q_cutoff_hz
    q_order: int = InverseSettings.q_order

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_number(owner, 'gain', self.gain, 0.0, False, 2.0, False)
        check_number(owner, 'q_cutoff_hz', self.q_cutoff_hz, 0.0)
        o = self.q_order
        if isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 1:
            raise ValueError(f'{owner}.q_order must be an integer >= 1, got {o!r}')


class MimoInverse:
    """P⁻¹ of a square LTI ``MimoModel`` (module docstring); ``apply(e)`` O(N·n²).

    Attributes: ``delay`` r [samples], ``markov`` H_r (m, m), ``zeros`` (the eigenvalues
    of A_z, the origin's included). ValueError at construction when the model does not
    allow an exact causal stable inverse, naming why.
    """

    def __init__(self, model: MimoModel) -> None:
        m, p = model.n_inputs, model.n_outputs
        if m != p:
            raise ValueError(f'{model.name}: the inverse needs a square model, got {p} '
                             f'outputs and {m} inputs')
        self.model = model
        self.delay, self.markov = _first_markov(model)
        h = self.markov
        if np.linalg.matrix_rank(h, tol=_MARKOV_RTOL * float(np.max(np.abs(h)))) < m:
            raise ValueError(f'{model.name}: the first non-zero Markov parameter H_'
                             f'{self.delay} = {np.array2string(h, precision=4)} is singular '
                             '(the joints have different delays): no exact inverse')
        self._car = model.c @ np.linalg.matrix_power(model.a, self.delay)   # C A^r
        self._hinv = np.linalg.inv(h)
        self._k = self._hinv @ self._car                # H⁻¹ C A^r (m, n)
        a_z = model.a - model.b @ self._k
        self._a_z = a_z
        self.zeros = np.linalg.eigvals(a_z) if a_z.size else np.zeros(0, complex)
        bad = self.zeros[np.abs(self.zeros) >= 1.0 - _UNIT_CIRCLE_TOL]
        if bad.size:
            shown = ', '.join(f'{z:.6g}' for z in bad)
            raise ValueError(f'{model.name}: transmission zeros on or outside the unit '
                             f'circle ({shown}): the exact causal inverse is unstable '
                             '(non-minimum phase); use mimo_norm_optimal or mimo_gradient')

    def apply(self, e: np.ndarray) -> np.ndarray:
        """δ = P⁻¹ e [A], (m, N), for the error e (p, N) [m]: e_n+r drives sample n,
        the last r samples of δ are 0.
        """
        e = np.asarray(e, dtype=float)
        m, n = self.model.n_inputs, e.shape[1]
        r = self.delay
        delta = np.zeros((m, n))
        if n <= r:
            return delta
        w = e[:, r:].T @ self._hinv.T                 # (N − r, m): H⁻¹ e_n+r
        bw = w @ self.model.b.T                         # B H⁻¹ e_n+r
        a_z = self._a_z
        xs = np.empty_like(bw)
        x = np.zeros(self.model.n_states)
        for i in range(n - r):                          # ξ_n+1 = A_z ξ_n + B H⁻¹ e_n+r
            xs[i] = x
            x = a_z @ x + bw[i]
        delta[:, :n - r] = (w - xs @ self._k.T).T       # δ_n = H⁻¹ e_n+r − H⁻¹C A^r ξ_n
        return delta


def _first_markov(model: MimoModel) -> tuple[int, np.ndarray]:
    """(r, H_r): the first Markov parameter that is not zero (relative to the round-off
    bound |C| |A|^(i−1) |B|); ValueError when H_0 … H_n are all zero (P = 0).
    """
    a, b, c, d = model.a, model.b, model.c, model.d
    scale = float(np.max(np.abs(c) @ np.abs(b))) if b.size else 0.0
    if np.max(np.abs(d), initial=0.0) > _MARKOV_RTOL * max(scale, 1e-300):
        return 0, d.copy()
    x, bound = b.copy(), np.abs(b)
    for i in range(1, model.n_states + 1):
        h = c @ x
        if np.max(np.abs(h)) > _MARKOV_RTOL * float(np.max(np.abs(c) @ bound)):
            return i, h
        x, bound = a @ x, np.abs(a) @ bound
    raise ValueError(f'{model.name}: the model has zero gain (all Markov parameters are '
                     'zero): it cannot be inverted')


class MimoInverseILC(LearningLaw):
    """The inverse-model learner of all joints at once: ``update(delta_u, trial)`` with
    Δu (n_joints, N) [A] and the trial's ``e`` (n_joints, N) [m] (e = r − y), projected
    onto |Δu| <= current_limit_a [A] (per joint or one for all); one joint also takes and
    returns 1-D arrays (a one-joint LTI ``DesignModel`` is taken as its MimoModel).
    """

    name = 'mimo_inverse'

    def __init__(self, settings: MimoInverseSettings, model: Any, dt: float,
                 current_limit_a: float | Sequence[float] = math.inf) -> None:
        super().__init__(dt)
        #: the one-joint DesignModel the law was built from (None for a MimoModel)
        self.siso_model = model if isinstance(model, DesignModel) else None
        model = mimo_law_model(self.name, model, self.dt)
        if settings.q_cutoff_hz > 0.0 and settings.q_cutoff_hz >= 0.5 / self.dt:
            raise ValueError(f'MimoInverseSettings.q_cutoff_hz = {settings.q_cutoff_hz!r} Hz '
                             f'must be below the Nyquist frequency {0.5 / self.dt!r} Hz')
        self.settings, self.model = settings, model
        self.inverse = MimoInverse(model)
        self.joint_limits_a = joint_limits(current_limit_a, model.n_inputs)
        self.current_limit_a = float(np.min(self.joint_limits_a))

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_k+1 (n_joints, N) [A] from Δu_k and trial k's error ``e`` (n_joints, N)."""
        du, e, one = mimo_trial(self.name, self.model, delta_u, trial)
        s = self.settings
        new = du + s.gain * self.inverse.apply(e)
        if s.q_cutoff_hz > 0.0:
            new = np.vstack([q_filter(row, self.dt, s.q_cutoff_hz, s.q_order) for row in new])
        return joint_limited(self, new, one)
