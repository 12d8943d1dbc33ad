"""The lifted PD-type iteration on a short horizon: the learning operator L, the
zero-phase Q-filter Q and M = Q(I − L P) as dense n × n matrices, and the relative
degree of the Markov parameters. Pure numpy (no rclpy).
"""
from __future__ import annotations


import numpy as np


from .ilc import ILCSettings, lead_learning_operator, q_filter

__all__ = ['RHO_TOL', 'lifted_learning_operator', 'lifted_q_filter', 'lifted_iteration_matrix',
           'relative_degree']

#: ρ within this of 1 counts as 1 (the verdicts' tolerance).
RHO_TOL = 1e-9


def lifted_learning_operator(n: int, dt: float, settings: ILCSettings) -> np.ndarray:
    """L (n × n) of ``lead_learning_operator``, end-of-trial hold included: the
    operator applied to the identity (it indexes along axis 0, so column j is L e_j).
    """
    return lead_learning_operator(np.eye(int(n)), dt, settings.kp, settings.kd_s,
                                  settings.lead_samples)


def lifted_q_filter(n: int, dt: float, settings: ILCSettings) -> np.ndarray:
    """Q (n × n) of ``q_filter`` (zero-phase, zero initial state): column j = Q e_j."""
    n = int(n)
    if settings.q_cutoff_hz == 0.0:
        return np.eye(n)
    q = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[j] = 1.0
        q[:, j] = q_filter(e, dt, settings.q_cutoff_hz, settings.q_order)
        e[j] = 0.0
    return q


def lifted_iteration_matrix(p: np.ndarray, l_op: np.ndarray, q: np.ndarray) -> np.ndarray:
    """M = Q(I − L P): Δu_k+1 = M Δu_k + Q L d."""
    n = p.shape[0]
    return q @ (np.eye(n) - l_op @ p)


def relative_degree(h: np.ndarray) -> int:
    """Index of the first non-zero Markov parameter (its size if all are zero)."""
    scale = float(np.max(np.abs(h))) if h.size else 0.0
    if scale == 0.0:
        return h.size
    nz = np.flatnonzero(np.abs(h) > 1e-12 * scale)
    return int(nz[0])


# ------------------------------------------------------------ linear trials
