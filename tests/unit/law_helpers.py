"""Shared helper of the law tests: learning on the exact (linear) model."""
from __future__ import annotations

import numpy as np


def exact_model_norms(law, model, d: np.ndarray, iterations: int) -> tuple[list[float], np.ndarray]:
    """Iterate ``law`` with the design model as the plant: e_k = d − P Δu_k (d the
    error with Δu = 0 [m]). Returns (‖e_k‖ for k = 0 .. iterations−1, last Δu).
    """
    du = np.zeros(d.size)
    norms = []
    for _ in range(iterations):
        e = d - model.forward(du)
        norms.append(float(np.linalg.norm(e)))
        du = law.update(du, {'e': e})
    return norms, du
