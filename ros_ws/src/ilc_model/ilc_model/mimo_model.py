"""MIMO discrete design model of n coupled joints (pure numpy / scipy, no rclpy).

The MIMO sibling of ``design_model.DesignModel``: the closed loops of all joints with
their PDs, feed-forward currents Δu [A] (m inputs, one per joint) to positions y [m]
(p outputs):

    ξ_n+1 = A ξ_n + B Δu_n,   y_n = C ξ_n + D Δu_n,   ξ_0 = 0

(LTI: A (n, n), B (n, m), C (p, n), D (p, m)). Signals are (channels, N) arrays, row j
= joint j. ``forward`` (y = P Δu) and ``adjoint`` (Pᵀ e, the model run backwards in
time) are state recursions, O(N·n²); nothing here builds the lifted matrix except
``lifted`` (tests, small N).

``coupled_closed_loop`` builds it from a ``MultiAxisSimulation``: each joint's linear
plant (Coulomb friction left out, as ``pd_loop.closed_loop_lti``), the force coupling
(entry (i, j): the fraction of joint j's motor force km_j·i_j acting on joint i, so it
couples the total currents, feedback included), ZOH at dt and each joint's PD
u_fb = Kp (r − y) + Kd (ṙ − v) closed in the nodes' sample order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .design_model import DesignModel, power_iteration_norm
from .discretise import zoh

__all__ = ['MimoModel', 'coupled_closed_loop']


@dataclass(frozen=True, eq=False)
class MimoModel:
    """LTI MIMO model Δu [A] (m,) → y [m] (p,) at sample time ``dt`` [s].

    Attributes
    ----------
    a (n, n), b (n, m), c (p, n), d (p, m); dt [s]; name (text, for messages);
    joint_names: the joint of each input and output, in order (empty: not named).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float
    name: str = 'mimo model'
    joint_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        a = np.atleast_2d(np.asarray(self.a, dtype=float))
        n = a.shape[0]
        if a.shape != (n, n):
            raise ValueError(f'{self.name}: A must be (n, n), got shape {a.shape}')
        b = np.asarray(self.b, dtype=float).reshape(n, -1)
        c = np.asarray(self.c, dtype=float).reshape(-1, n)
        d = np.asarray(self.d, dtype=float)
        d = np.zeros((c.shape[0], b.shape[1])) if d.ndim == 0 and d == 0 else d
        if d.shape != (c.shape[0], b.shape[1]):
            raise ValueError(f'{self.name}: D must be ({c.shape[0]}, {b.shape[1]}), '
                             f'got {d.shape}')
        for key, arr in (('A', a), ('B', b), ('C', c), ('D', d)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{self.name}: {key} has non-finite entries')
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f'{self.name}: dt must be finite and > 0, got {self.dt!r}')
        for key, arr in (('a', a), ('b', b), ('c', c), ('d', d)):
            object.__setattr__(self, key, arr)
        object.__setattr__(self, 'dt', float(self.dt))
        object.__setattr__(self, 'joint_names', tuple(str(j) for j in self.joint_names))

    ltv = False

    @property
    def n_states(self) -> int:
        return int(self.a.shape[0])

    @property
    def n_inputs(self) -> int:
        return int(self.b.shape[1])

    @property
    def n_outputs(self) -> int:
        return int(self.c.shape[0])

    @classmethod
    def from_siso(cls, model: DesignModel) -> 'MimoModel':
        """The one-input, one-output ``DesignModel`` (LTI) as a MimoModel."""
        if model.ltv:
            raise ValueError(f'{model.name}: a MimoModel is LTI; the model is time-varying')
        return cls(model.a, model.b[:, None], model.c[None, :], np.array([[model.d]]),
                   model.dt, name=model.name)

    def check_dt(self, dt: float) -> None:
        """Raise ValueError when the trial's sample time differs from the model's."""
        if abs(float(dt) - self.dt) > 1e-9 * self.dt:
            raise ValueError(f'{self.name}: model sample time {self.dt!r} s differs from the '
                             f'trial sample time {float(dt)!r} s')

    def stable(self) -> bool:
        """All eigenvalues of A strictly inside the unit circle."""
        return bool(np.all(np.abs(np.linalg.eigvals(self.a)) < 1.0))

    def _signal(self, x: np.ndarray, rows: int, what: str) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1 and rows == 1:
            x = x[None, :]
        if x.ndim != 2 or x.shape[0] != rows:
            raise ValueError(f'{self.name}: {what} must be ({rows}, N), got shape {x.shape}')
        return x

    def forward(self, u: np.ndarray) -> np.ndarray:
        """Y = P u [m], (p, N), for the input u [A] (m, N), zero initial state."""
        u = self._signal(u, self.n_inputs, 'the input')
        bu = u.T @ self.b.T                         # (N, n)
        xs = np.empty_like(bu)
        x = np.zeros(self.n_states)
        a = self.a
        for k in range(bu.shape[0]):
            xs[k] = x
            x = a @ x + bu[k]
        return (xs @ self.c.T + u.T @ self.d.T).T

    def adjoint(self, e: np.ndarray) -> np.ndarray:
        """Pᵀ e, (m, N): λ_n = Aᵀ λ_n+1 + Cᵀ e_n (λ_N = 0), (Pᵀe)_n = Dᵀ e_n + Bᵀ λ_n+1."""
        e = self._signal(e, self.n_outputs, 'the error')
        ce = e.T @ self.c                           # (N, n): Cᵀ e_n
        lam_next = np.empty_like(ce)                # λ_n+1
        lam = np.zeros(self.n_states)
        at = self.a.T
        for k in range(ce.shape[0] - 1, -1, -1):
            lam_next[k] = lam
            lam = at @ lam + ce[k]
        return (lam_next @ self.b + e.T @ self.d).T

    def operator_norm(self, n: int, iterations: int = 60, seed: int = 0) -> float:
        """Largest singular value of P on n samples (power iteration, O(N) each) [m/A]."""
        return power_iteration_norm(self.forward, self.adjoint, (self.n_inputs, int(n)),
                                    iterations, seed)

    def lifted(self, n: int) -> np.ndarray:
        """Dense P (p·n × m·n), blocks by channel (row block i = output i's n samples);
        for tests and small n only.
        """
        n = int(n)
        m = self.n_inputs
        cols = []
        for j in range(m):
            for k in range(n):
                u = np.zeros((m, n))
                u[j, k] = 1.0
                cols.append(self.forward(u).ravel())
        return np.array(cols).T


def coupled_closed_loop(sim: Any, kps: Sequence[float], kds: Sequence[float],
                        dt: float | None = None) -> MimoModel:
    """The MIMO closed loop Δu (n_joints) → y (n_joints) of a ``MultiAxisSimulation``
    (its joints' ``plant``, its ``force_coupling``) with one PD per joint, Kp [A/m],
    Kd [A·s/m]; ZOH at ``dt`` [s] (default: the simulation's).
    """
    joints = list(sim.joints)
    nj = len(joints)
    if len(kps) != nj or len(kds) != nj:
        raise ValueError(f'{len(kps)} Kp and {len(kds)} Kd for {nj} joints: give one per joint')
    dt = float(sim.dt if dt is None else dt)
    plants = [j.plant for j in joints]
    sizes = [p.n_states for p in plants]
    off = np.concatenate([[0], np.cumsum(sizes)])
    n = int(off[-1])
    a = np.zeros((n, n))
    b = np.zeros((n, nj))
    k_pd = np.zeros((nj, n))
    c = np.zeros((nj, n))
    coupling = (np.zeros((nj, nj)) if sim.force_coupling is None
                else np.asarray(sim.force_coupling, float))
    for i, p in enumerate(plants):
        s = slice(off[i], off[i + 1])
        a[s, s] = p.a
        for j, q in enumerate(plants):
            b[s, j] += coupling[i, j] * q.motor_constant_n_per_a * np.asarray(p.b_dist, float)
        b[s, i] += np.asarray(p.b_i, float)
        for name, g in (('Kp', kps[i]), ('Kd', kds[i])):
            if not (math.isfinite(g) and g >= 0.0):
                raise ValueError(f'{name} of joint {i} must be finite and >= 0, got {g!r}')
        k_pd[i, s] = kps[i] * np.asarray(p.c_y, float) + kds[i] * np.asarray(p.c_v, float)
        c[i, s] = np.asarray(p.c_y, float)
    phi, gamma = zoh(a, b, dt)
    return MimoModel(phi - gamma @ k_pd, gamma, c, np.zeros((nj, nj)), dt,
                     name=f'{nj}-joint coupled closed loop',
                     joint_names=tuple(str(j) for j in getattr(sim, 'joint_names', ())))
