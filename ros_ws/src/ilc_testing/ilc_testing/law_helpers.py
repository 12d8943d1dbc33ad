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


# The quadruple-tank process (K. H. Johansson, "The quadruple-tank process: a
# multivariable laboratory process with an adjustable zero", IEEE Trans. Control Syst.
# Technol. 8(3), 2000), linearised at its operating points: pump voltages v1, v2 [V] ->
# level sensor voltages y1, y2 [V] (kc = 0.5 V/cm), continuous (ZOH at the trial's dt).
# A1 = A3 = 28, A2 = A4 = 32 cm²; T_i = (A_i/a_i)·sqrt(2 h_i/g). Minimum phase (P−):
# T = 62, 90, 23, 30 s, k = 3.33, 3.35 cm³/(V·s), γ = 0.70, 0.60; non-minimum phase
# (P+): T = 63, 91, 39, 56 s, k = 3.14, 3.29, γ = 0.43, 0.34 (a zero at s = +0.013).
# A model file of a plant the project did not write (test_mimo_inverse).
def quadruple_tank(minimum_phase: bool = True) -> str:
    """The quadruple tank at P− (``minimum_phase``) or P+ as a mimo_plant model file."""
    a1, a2 = 28.0, 32.0
    t, k, g = (((62.0, 90.0, 23.0, 30.0), (3.33, 3.35), (0.70, 0.60)) if minimum_phase
               else ((63.0, 91.0, 39.0, 56.0), (3.14, 3.29), (0.43, 0.34)))
    a = [[-1 / t[0], 0.0, a1 / (a1 * t[2]), 0.0], [0.0, -1 / t[1], 0.0, a2 / (a2 * t[3])],
         [0.0, 0.0, -1 / t[2], 0.0], [0.0, 0.0, 0.0, -1 / t[3]]]
    b = [[g[0] * k[0] / a1, 0.0], [0.0, g[1] * k[1] / a2], [0.0, (1 - g[1]) * k[1] / a1],
         [(1 - g[0]) * k[0] / a2, 0.0]]
    c = [[0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0]]
    return (f'mimo_plant:\n  a: {a}\n  b: {b}\n  c: {c}\n  dt: 0\n'
            'joint_names: [tank_1, tank_2]\n')
