"""Lifted (Toeplitz) maps of discrete LTI systems: Markov parameters in O(√N) matrix
products, and the dense lower-triangular matrix of a short horizon (pure numpy / scipy).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = ['impulse_responses', 'lifted_toeplitz']


def impulse_responses(a: np.ndarray, rows: np.ndarray, inputs: np.ndarray,
                      n: int) -> np.ndarray:
    """h[r, q, i] = rows[r] · a^(i−1) · inputs[:, q] for i = 1 .. n−1, h[..., 0] = 0: the
    Markov parameters of x_i+1 = a x_i + inputs u_i, outputs rows · x, in blocks of
    m = ⌈√n⌉ samples (a^j · inputs for j < m, then the rows times a^(m b) block by
    block): 2√n small products instead of n (10,000 samples: ~100 products, not 10,000).

    Args:
        a: (s, s) state matrix; rows: (p, s) output rows; inputs: (s, q) input columns.
        n: number of samples.
    """
    a = np.asarray(a, dtype=float)
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    inputs = np.asarray(inputs, dtype=float).reshape(a.shape[0], -1)
    n = int(n)
    h = np.zeros((rows.shape[0], inputs.shape[1], max(n, 0)))
    if n <= 1:
        return h
    m = math.isqrt(n - 1) + 1                          # block length: m² >= n − 1
    powers = np.empty((m,) + inputs.shape)             # a^j · inputs, j < m
    powers[0] = inputs
    for j in range(1, m):
        powers[j] = a @ powers[j - 1]
    a_m = a @ np.linalg.matrix_power(a, m - 1)         # a^m
    left = rows                                        # rows · a^(m b)
    for start in range(1, n, m):                       # samples start .. start + m − 1
        count = min(m, n - start)
        h[:, :, start:start + count] = np.einsum('ps,jsq->pqj', left, powers[:count])
        left = left @ a_m
    return h


def lifted_toeplitz(h: np.ndarray) -> np.ndarray:
    """Lower-triangular Toeplitz matrix P[n, j] = h[n − j] (n >= j)."""
    h = np.asarray(h, dtype=float)
    return scipy.linalg.toeplitz(h, np.zeros_like(h))
