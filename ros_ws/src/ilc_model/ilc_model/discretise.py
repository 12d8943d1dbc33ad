"""Zero-order-hold discretisation of continuous LTI models (pure numpy / scipy).

``zoh(a, b, h)`` is ``scipy.signal.cont2discrete(..., method='zoh')``'s own formula,
``expm([[A, B], [0, 0]]·h) = [[Φ, Γ], [0, I]]``, with ``scipy.linalg.expm``, for two
reasons: it is batched over a leading axis (the friction-linearised loop discretises
1025 damping levels at once), and it keeps ``scipy.signal`` out of the nodes' start
(``import scipy.signal`` costs seconds of CPU on a 2-core machine). It agrees with
``cont2discrete`` to round-off (ros_ws/src/ilc_model/test/test_discretise.py); user models given as
continuous python-control systems are discretised by ``control.c2d``
(``model_file``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = ['zoh']


def zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of dx/dt = A x + B u with u held over ``h`` [s]: x⁺ = Φ x + Γ u.

    ``a``: (..., n, n); ``b``: (..., n, m), or (..., n) for one input (Γ then (..., n)).
    """
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f'the hold time must be finite and > 0 s, got {h!r}')
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    one_input = b.ndim == a.ndim - 1
    if one_input:
        b = b[..., None]
    n, m = a.shape[-1], b.shape[-1]
    lead = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    aug = np.zeros(lead + (n + m, n + m))
    aug[..., :n, :n] = a
    aug[..., :n, n:] = b
    e = scipy.linalg.expm(aug * h)
    phi, gamma = e[..., :n, :n].copy(), e[..., :n, n:].copy()
    return phi, (gamma[..., 0] if one_input else gamma)
