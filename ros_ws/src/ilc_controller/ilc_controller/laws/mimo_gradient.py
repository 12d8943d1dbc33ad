"""MIMO gradient (adjoint) ILC on coupled joints: Δu_k+1 = Δu_k + β S⁻¹ Pᵀ Q e_k.

P is the coupled model of all joints (``ilc_model.mimo_model.MimoModel``, ξ_n+1 =
A ξ_n + B δ_n, z_n = C ξ_n + D δ_n); Pᵀ is its adjoint, the costate sweep run backwards
in time (``MimoModel.adjoint``: one n × n product per sample, O(N·n²)). Q (per output)
and S (per input) are diagonal, one weight per joint (``joint_error_scale`` /
``joint_change_scale`` as ``mimo_norm_optimal``). It is the steepest descent of
‖e_k+1‖²_Q in the metric of S: for the exact model e_k+1 = (I − β P S⁻¹ Pᵀ Q) e_k, and
‖e‖_Q falls monotonically when 0 < β < 2/σ², σ = ‖Q^½ P S^−½‖. β = step_fraction · 2/σ²,
σ the larger of a power iteration on the trial length (O(N) per iteration) and the
largest singular value of Q^½ G(e^jω) S^−½ on 4000 frequencies (the H∞ norm, which
bounds ‖·‖ on any horizon), times 1.001.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ilc_model.design_model import DesignModel, power_iteration_norm

from .base import LearningLaw
from .gradient import GradientSettings
from .mimo_norm_optimal import (_weights, joint_limited, joint_limits, mimo_law_model,
                                mimo_trial)

__all__ = ['MimoGradientSettings', 'MimoGradientILC']


@dataclass(frozen=True)
class MimoGradientSettings(GradientSettings):
    """As ``GradientSettings``: step_fraction of the monotonic bound in (0, 1) and the
    power iterations for σ (>= 1).
    """


class MimoGradientILC(LearningLaw):
    """The adjoint learner of all joints at once: ``update(delta_u, trial)`` with Δu
    (n_joints, N) [A] and the trial's ``e`` (n_joints, N) [m] (e = r − y), projected onto
    |Δu| <= current_limit_a [A] (per joint or one for all); one joint also takes and
    returns 1-D arrays (a one-joint LTI ``DesignModel`` is taken as its MimoModel).
    ``beta``: β of the last update.
    """

    name = 'mimo_gradient'

    def __init__(self, settings: MimoGradientSettings, model: Any, dt: float,
                 current_limit_a: float | Sequence[float] = math.inf,
                 joint_error_scale: Sequence[float] | float = 1.0,
                 joint_change_scale: Sequence[float] | float = 1.0) -> None:
        super().__init__(dt)
        #: the one-joint DesignModel the law was built from (None for a MimoModel)
        self.siso_model = model if isinstance(model, DesignModel) else None
        model = mimo_law_model(self.name, model, self.dt)
        self.settings, self.model = settings, model
        nj = model.n_inputs
        self.joint_limits_a = joint_limits(current_limit_a, nj)
        self.current_limit_a = float(np.min(self.joint_limits_a))
        self.q = _weights(joint_error_scale, model.n_outputs, 'error scale')[:, None]
        s = _weights(joint_change_scale, nj, 'change scale')
        if np.any(s <= 0.0):
            raise ValueError(f'change scale must be > 0 per joint, got {s.tolist()}')
        self.s_inv = (1.0 / s)[:, None]
        self._sigma: dict[int, float] = {}
        self.beta = math.nan

    def operator_norm(self, n: int) -> float:
        """σ >= ‖Q^½ P S^−½‖ on n samples [m/A] (power iteration, cached per n)."""
        if n not in self._sigma:
            qh, sh = np.sqrt(self.q), np.sqrt(self.s_inv)
            m = self.model
            sigma = power_iteration_norm(lambda x: qh * m.forward(sh * x),
                                         lambda y: sh * m.adjoint(qh * y),
                                         (m.n_inputs, int(n)), self.settings.power_iterations,
                                         0)
            self._sigma[n] = 1.001 * max(sigma, self._hinf(qh, sh))
        return self._sigma[n]

    def _hinf(self, qh: np.ndarray, sh: np.ndarray, points: int = 4000) -> float:
        """Max over ω of σ_max(Q^½ G(e^jω) S^−½) on a grid (0 when A is not stable)."""
        m = self.model
        if not m.stable():
            return 0.0
        z = np.exp(1j * np.linspace(0.0, np.pi, points))
        res = np.linalg.solve(z[:, None, None] * np.eye(m.n_states) - m.a, m.b)
        g = m.c @ res + m.d                            # (F, p, m)
        g = qh[None, :, :] * g * sh[:, 0][None, None, :]
        return float(np.max(np.linalg.svd(g, compute_uv=False)))

    def step(self, e: np.ndarray, n: int) -> np.ndarray:
        """β S⁻¹ Pᵀ Q e [A], (n_joints, N), for the error e (n_joints, N) [m]."""
        sigma = self.operator_norm(n)
        if sigma == 0.0:
            raise ValueError(f'{self.model.name}: the model has zero gain (P = 0)')
        self.beta = self.settings.step_fraction * 2.0 / sigma ** 2
        return self.beta * self.s_inv * self.model.adjoint(self.q * e)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_k+1 (n_joints, N) [A] from Δu_k and trial k's error ``e`` (n_joints, N)."""
        du, e, one = mimo_trial(self.name, self.model, delta_u, trial)
        return joint_limited(self, du + self.step(e, du.shape[1]), one)
