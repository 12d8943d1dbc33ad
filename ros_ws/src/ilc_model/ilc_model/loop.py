"""The linear closed loop a learning law acts on, as O(N) maps (pure numpy, no rclpy).

A trial of a linear loop with the feed-forward Δu [A] added at the plant input is

    y = y₀ + P Δu,   u_fb = u_fb,₀ + P_fb Δu,   e = r − y,

with y₀, u_fb,₀ the trial without learning (Δu = 0; trial 0 of an experiment), P the
map Δu → y (the ``DesignModel`` of the model-based laws) and P_fb the map Δu → u_fb
(the feedback controller's reply; 0 without a controller). ``FeedbackLoop`` holds
these maps and runs a trial in O(N log N) (``DesignModel.forward``). It is built

- from a plant G (current [A] → position [m]) and an optional controller C
  (e = r − y [m] → current [A]), discrete python-control systems at the same dt
  (``from_systems``, used by ``model_file.load_loop``): P = G/(1 + CG),
  P_fb = −CG/(1 + CG), y₀ = T r with T = CG/(1 + CG), u_fb,₀ = C/(1 + CG) r;
- from the slider's sampled PD loop (``pd_loop.SampledClosedLoop``, friction left out;
  ``from_pd_loop``): its reference input w = Kp r + Kd ṙ enters where Δu does, so
  y₀ = P w and u_fb,₀ = w + P_fb w.

The velocity signal ``v`` of a trial is the backward difference of y (the slider's
measured velocity where the loop knows it: ``from_pd_loop``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .design_model import DesignModel

__all__ = ['FeedbackLoop']


def _lti(sys: Any, dt: float, name: str) -> DesignModel:
    """The SISO DesignModel of a discrete python-control system."""
    import control
    ss = control.ss(sys)
    a, b, c, d = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    if a.size == 0:                      # a static gain: one dummy state keeps the shapes
        a, b, c = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1))
    return DesignModel(a, b.reshape(-1), c.reshape(-1), float(d.reshape(-1)[0]), dt, name=name)


@dataclass(frozen=True, eq=False)
class FeedbackLoop:
    """A linear loop's trial maps (module docstring).

    Attributes
    ----------
    to_output : P, Δu [A] → y [m].
    to_feedback : P_fb, Δu [A] → u_fb [A]; None without a feedback controller.
    free : r [m] (N,) → (y₀ [m], u_fb,₀ [A]), the trial with Δu = 0.
    velocity : (r, Δu) → v [m/s] of a trial, or None for the backward difference of y.
    pd_gains : (Kp [A/m], Kd [A·s/m]) of a PD loop (``from_pd_loop``), else None.
    name : text for messages.
    """

    to_output: DesignModel
    to_feedback: DesignModel | None
    free: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    name: str = 'loop'
    velocity: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    pd_gains: tuple[float, float] | None = None

    @property
    def dt(self) -> float:
        return self.to_output.dt

    @property
    def has_feedback(self) -> bool:
        """True when a feedback controller closes the loop (u_fb is not always 0)."""
        return self.to_feedback is not None

    @classmethod
    def from_systems(cls, plant: Any, controller: Any | None, dt: float,
                     name: str = 'loop') -> 'FeedbackLoop':
        """The loop of python-control systems G (plant) and C (controller, or None)."""
        import control
        if controller is None:
            to_y = _lti(plant, dt, name)
            return cls(to_y, None, lambda r: (np.zeros_like(r), np.zeros_like(r)), name)
        to_y = _lti(control.feedback(plant, controller, sign=-1), dt, name)
        open_loop = control.series(controller, plant)
        to_fb = _lti(-control.feedback(open_loop, 1, sign=-1), dt, f'{name} (u_fb)')
        tracking = _lti(control.feedback(open_loop, 1, sign=-1), dt, f'{name} (r → y)')
        effort = _lti(control.feedback(controller, plant, sign=-1), dt, f'{name} (r → u_fb)')

        def free(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return tracking.forward(r), effort.forward(r)
        return cls(to_y, to_fb, free, name)

    @classmethod
    def from_pd_loop(cls, loop: Any, name: str = 'slider PD loop') -> 'FeedbackLoop':
        """The loop of a ``pd_loop.SampledClosedLoop`` (Coulomb friction left out)."""
        dt = float(loop.dt)
        to_y = DesignModel(loop.a_cl, loop.gamma_i, loop.c_y, 0.0, dt, name=name)
        to_fb = DesignModel(loop.a_cl, loop.gamma_i, -loop.k, 0.0, dt, name=f'{name} (u_fb)')
        to_v = DesignModel(loop.a_cl, loop.gamma_i, loop.c_v, 0.0, dt, name=f'{name} (v)')
        kp, kd = float(loop.pd_kp), float(loop.pd_kd)

        def reference_input(r: np.ndarray) -> np.ndarray:
            rdot = np.gradient(r, dt) if r.size > 1 else np.zeros_like(r)
            return kp * r + kd * rdot

        def free(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            w = reference_input(r)
            return to_y.forward(w), w + to_fb.forward(w)

        def velocity(r: np.ndarray, du: np.ndarray) -> np.ndarray:
            return to_v.forward(reference_input(r) + du)
        return cls(to_y, to_fb, free, name, velocity, (kp, kd))

    def trial(self, reference: np.ndarray, delta_u: np.ndarray,
              free: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """The signals of one trial (the laws' trial mapping: t, r, y, v, e, u_fb, u_ff,
        u) for the reference r [m] and feed-forward Δu [A]; ``free``: ``self.free(r)``
        computed once for many trials.
        """
        r = np.asarray(reference, dtype=float)
        du = np.asarray(delta_u, dtype=float)
        if r.shape != du.shape or r.ndim != 1:
            raise ValueError(f'reference {r.shape} and Δu {du.shape} must be equal 1-D arrays')
        y0, ufb0 = self.free(r) if free is None else free
        y = y0 + self.to_output.forward(du)
        u_fb = ufb0 + (self.to_feedback.forward(du) if self.to_feedback is not None else 0.0)
        if self.velocity is not None:
            v = self.velocity(r, du)
        else:
            v = np.concatenate([[0.0], np.diff(y)]) / self.dt
        t = np.arange(r.size) * self.dt
        return {'t': t, 'r': r, 'y': y, 'v': v, 'e': r - y, 'u_fb': np.asarray(u_fb, float),
                'u_ff': du.copy(), 'u': u_fb + du}
