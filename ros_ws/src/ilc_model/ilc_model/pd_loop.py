"""The slider's closed loop with its PD, as discrete linear models (pure numpy / scipy).

Design model: the linear part of a ``slider.LinearFrictionPlant`` (Coulomb friction left
out), the PD u_fb = Kp·(r − y) + Kd·(ṙ − v) = w − K·x with K = Kp·c_y + Kd·c_v, and the
sample order of the nodes: y_n, v_n measured, u_n = u_fb,n + Δu_n held (ZOH) over
[t_n, t_n+1]. Sampled closed loop

    x_n+1 = A_cl x_n + Γ (Δu_n + w_n) + Γ_d F_n,   A_cl = Φ − Γ K.

``closed_loop_lti`` is its ``DesignModel`` Δu → y; ``closed_loop_ltv`` the one linearised
along a trial's measured velocity v_n: the Coulomb force −dc·tanh(slope·v) becomes the
damping dc·slope·sech²(slope·v_n) [N·s/m] on the relative velocity, held over sample n
(ZOH on a grid of damping levels, interpolated per sample: ``FrictionLinearisation``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .design_model import DesignModel, ModelSource
from .discretise import zoh
from .lifted import impulse_responses

__all__ = ['SampledClosedLoop', 'sampled_closed_loop', 'markov_parameters', 'closed_loop_lti',
           'closed_loop_ltv', 'FrictionLinearisation', 'friction_damping']

_LEVELS = 1025        # damping levels of the LTV discretisation grid


@dataclass(frozen=True)
class SampledClosedLoop:
    """Exact ZOH model of the PD loop at sample time ``dt`` [s] (linear part only).

    x_n+1 = a_cl x_n + gamma_i (Δu_n + w_n) + gamma_d F_dist,n with
    w_n = Kp r_n + Kd ṙ_n; u_fb,n = w_n − k x_n; y_n = c_y x_n; v_n = c_v x_n.
    """

    phi: np.ndarray
    gamma_i: np.ndarray
    gamma_d: np.ndarray
    a_cl: np.ndarray
    k: np.ndarray
    c_y: np.ndarray
    c_v: np.ndarray
    dt: float
    pd_kp: float
    pd_kd: float


def sampled_closed_loop(plant: Any, dt: float, pd_kp: float, pd_kd: float) -> SampledClosedLoop:
    """ZOH-discretise the linear part of ``plant`` (a ``LinearFrictionPlant``) and close
    the PD loop Kp [A/m], Kd [A·s/m] in the nodes' sample order.
    """
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    for name, g in (('pd_kp', pd_kp), ('pd_kd', pd_kd)):
        if not (math.isfinite(g) and g >= 0.0):
            raise ValueError(f'{name} must be finite and >= 0, got {g!r}')
    b = np.column_stack([plant.b_i, plant.b_dist])
    phi, gamma = zoh(plant.a, b, dt)
    gi, gd = gamma[:, 0].copy(), gamma[:, 1].copy()
    c_y = np.asarray(plant.c_y, dtype=float)
    c_v = np.asarray(plant.c_v, dtype=float)
    k = pd_kp * c_y + pd_kd * c_v
    return SampledClosedLoop(phi=phi, gamma_i=gi, gamma_d=gd, a_cl=phi - np.outer(gi, k), k=k,
                             c_y=c_y, c_v=c_v, dt=float(dt), pd_kp=float(pd_kp),
                             pd_kd=float(pd_kd))


def _pd_row(plant: Any, pd_kp: float, pd_kd: float) -> np.ndarray:
    for name, g in (('pd_kp', pd_kp), ('pd_kd', pd_kd)):
        if not (math.isfinite(g) and g >= 0.0):
            raise ValueError(f'{name} must be finite and >= 0, got {g!r}')
    return pd_kp * np.asarray(plant.c_y, float) + pd_kd * np.asarray(plant.c_v, float)


def closed_loop_lti(plant: Any, dt: float, pd_kp: float, pd_kd: float) -> DesignModel:
    """LTI model Δu → y of a ``LinearFrictionPlant``'s linear part with the PD
    u_fb = Kp (r − y) + Kd (ṙ − v) closed in the nodes' sample order.
    """
    loop = sampled_closed_loop(plant, dt, pd_kp, pd_kd)
    return DesignModel(loop.a_cl, loop.gamma_i, loop.c_y, 0.0, dt,
                       name=f'{getattr(plant, "name", "plant")} LTI closed loop')


def friction_damping(plant: Any, v: np.ndarray) -> np.ndarray:
    """Slope of the Coulomb force, dc·slope·sech²(slope·v) [N·s/m], at velocities v [m/s]."""
    dc = float(plant.coulomb_friction_n)
    slope = float(plant.coulomb_slope_s_per_m)
    x = np.minimum(np.abs(slope * np.asarray(v, float)), 350.0)   # cosh(350)² < inf
    return dc * slope / np.cosh(x) ** 2


class FrictionLinearisation(ModelSource):
    """A ``base.ModelSource``: Builds the LTV closed-loop model of a ``LinearFrictionPlant``
    along a trial's velocities (see ``closed_loop_ltv``). The ZOH of the linearised A is computed
    once, at construction, on a uniform grid of 1025 damping levels from 0 to
    dc·slope (the two ends: moving fast and at rest, exact); per trial each sample's
    Φ, Γ are interpolated linearly between the two neighbouring levels (Table-1
    rigid and flexible plants: relative error of Φ, Γ < 4e-7), O(N).
    """

    def __init__(self, plant: Any, dt: float, pd_kp: float, pd_kd: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        self.plant, self.dt = plant, float(dt)
        self.k = _pd_row(plant, pd_kp, pd_kd)
        a = np.asarray(plant.a, float)
        bf = np.asarray(plant.b_f, float)
        cv = np.asarray(plant.c_v, float)
        bi = np.asarray(plant.b_i, float)
        top = float(plant.coulomb_friction_n) * float(plant.coulomb_slope_s_per_m)
        self.grid = np.linspace(0.0, top, _LEVELS) if top > 0.0 else np.zeros(1)
        phi, gam = zoh(a[None] - self.grid[:, None, None] * np.outer(bf, cv)[None],
                        np.broadcast_to(bi, (self.grid.size, a.shape[0])), dt)
        self._a_cl = phi - gam[:, :, None] * self.k[None, None, :]
        self._gam = gam
        self._c_y = np.asarray(plant.c_y, float)
        self.name = f'{getattr(plant, "name", "plant")} LTV closed loop'

    ltv = True

    def model_for(self, trial: Any, n: int) -> DesignModel:
        """The model along the trial's measured velocity ``trial['v']`` [m/s]."""
        if 'v' not in trial:
            raise ValueError(f"trial data has no 'v' signal (the {self.name} is linearised "
                             f"along it); keys: {sorted(trial)}")
        v = np.asarray(trial['v'], dtype=float)
        if v.shape != (n,):
            raise ValueError(f"trial 'v' has shape {v.shape}, Δu has {n} samples")
        return self.model(v)

    def check_dt(self, dt: float) -> None:
        if abs(float(dt) - self.dt) > 1e-9 * self.dt:
            raise ValueError(f'{self.name}: model sample time {self.dt!r} s differs from the '
                             f'trial sample time {float(dt)!r} s')

    def model(self, v: np.ndarray) -> DesignModel:
        """The LTV model linearised along the velocities v_n [m/s] of a trial."""
        v = np.asarray(v, dtype=float)
        if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
            raise ValueError('v must be a non-empty finite 1-D array of velocities [m/s]')
        n = v.size
        c = np.broadcast_to(self._c_y, (n, self._c_y.size))
        if self.grid.size == 1:
            return DesignModel(np.broadcast_to(self._a_cl[0], (n,) + self._a_cl.shape[1:]),
                               np.broadcast_to(self._gam[0], (n, self._gam.shape[1])), c,
                               np.zeros(n), self.dt, name=self.name)
        pos = friction_damping(self.plant, v) / self.grid[-1] * (self.grid.size - 1)
        idx = np.minimum(pos.astype(np.int64), self.grid.size - 2)
        w = pos - idx
        a_cl = self._a_cl[idx] * (1.0 - w)[:, None, None] + self._a_cl[idx + 1] * w[:, None, None]
        gam = self._gam[idx] * (1.0 - w)[:, None] + self._gam[idx + 1] * w[:, None]
        return DesignModel(a_cl, gam, c, np.zeros(n), self.dt, name=self.name)


def closed_loop_ltv(plant: Any, dt: float, pd_kp: float, pd_kd: float,
                    v: np.ndarray) -> DesignModel:
    """LTV model Δu → y linearised along the measured velocities v_n [m/s] of a trial:
    per sample the continuous A − friction_damping(v_n)·b_f c_v, ZOH over dt, and the
    PD closed as in ``closed_loop_lti`` (one-off; ``FrictionLinearisation`` reuses
    the discretisation grid over trials).
    """
    return FrictionLinearisation(plant, dt, pd_kp, pd_kd).model(v)


def markov_parameters(loop: SampledClosedLoop, n: int, row: np.ndarray,
                      input_vector: np.ndarray | None = None) -> np.ndarray:
    """h_0 .. h_n−1: h_0 = 0, h_i = row · A_cl^(i−1) · input (default Γ, the current)."""
    b = loop.gamma_i if input_vector is None else np.asarray(input_vector, float)
    return impulse_responses(loop.a_cl, row, b, n)[0, 0]
