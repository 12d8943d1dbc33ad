"""Shared helper of the law tests: learning on the exact (linear) model."""
from __future__ import annotations

from typing import Any

import numpy as np


def exact_model_norms(law: Any, model: Any, d: np.ndarray,
                      iterations: int) -> tuple[list[float], np.ndarray]:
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


# Textbook DC-motor position plant K/(s(τs+1)), K = 20 m/(A·s), τ = 0.05 s, with a
# filtered PD controller (2 + 40 s)/(1 + 0.001 s) [A/m], both continuous (ZOH at dt): a
# model file the project did not write the model of (test_design_study, test_mimo_law,
# test_constrained_law).
DC_MOTOR = """plant:
  num: [20.0]
  den: [0.05, 1.0, 0.0]
controller:
  num: [2.0, 40.0]
  den: [0.001, 1.0]
"""
