"""Plant models of the belt-driven slider (continuous, with Coulomb friction).

Pure numpy / scipy (no rclpy). Units are SI: m, s, N, A. Sign convention: x and v
are positive along the rail away from the home end; a positive motor current i
gives a positive force km*i on the slider; Coulomb friction opposes the slider's
velocity relative to the frame.

Two models (paper eq. 1-4 and Table 1):

* ``LinearFrictionPlant.rigid``: states [v, x] of the slider (eq. 4) with the
  Coulomb friction dc*tanh(1000*v) of eq. 1,
  ``m*dv/dt = km*i - d*v - dc*tanh(slope*v) + F_dist``.
* ``LinearFrictionPlant.flexible``: motor (mass mm), slider (mass m) and frame
  (mass mf), absolute positions, states [v_m, x_m, v_s, x_s, v_f, x_f]:

  - motor:  ``mm*dv_m/dt = km*i - kb*(x_m - x_s) - cb*(v_m - v_s)``
  - slider: ``m*dv_s/dt = kb*(x_m - x_s) + cb*(v_m - v_s) - d*(v_s - v_f) + F_c + F_dist``
  - frame:  ``mf*dv_f/dt = -kf*x_f - cf*v_f - km*i + d*(v_s - v_f) - F_c``

  (the motor's reaction -km*i and the friction's reaction act on the frame), with
  ``F_c = -dc*tanh(slope*(v_s - v_f))``. The output is the slider position on the
  rail, ``y = x_s - x_f``, and the measured velocity is ``v_s - v_f``.

Both are ``dx/dt = A x + b_i*i + b_f*(F_c + F_dist)``. ``discretize`` gives the exact
zero-order-hold map of the linear part over one substep (matrix exponential of an
augmented matrix); the Coulomb and disturbance forces are held over a substep.
The exact ZOH keeps the stiff flexible model (motor/belt mode near 14 kHz) stable
at any substep; the held Coulomb term needs substeps well below m/(dc*slope)
(0.6 ms for the rigid model; the default 10 substeps of 0.1 ms are fine).

"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .discretise import zoh

__all__ = ['RigidParams', 'FlexibleParams', 'LinearFrictionPlant', 'DiscretePlant']


def _check_fields(obj: Any, nonnegative: frozenset[str] = frozenset()) -> None:
    """Raise ValueError naming the first field that is non-finite or non-positive.

    Fields listed in ``nonnegative`` may also be zero.
    """
    for f in fields(obj):
        value = getattr(obj, f.name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f'{type(obj).__name__}.{f.name} must be a number, '
                             f'got {value!r}') from None
        if not math.isfinite(value):
            raise ValueError(f'{type(obj).__name__}.{f.name} must be finite, got {value!r}')
        if f.name in nonnegative:
            if value < 0.0:
                raise ValueError(f'{type(obj).__name__}.{f.name} must be >= 0, got {value!r}')
        elif value <= 0.0:
            raise ValueError(f'{type(obj).__name__}.{f.name} must be > 0, got {value!r}')


@dataclass(frozen=True)
class RigidParams:
    """Parameters of the rigid slider (paper eq. 4, Table 1).

    Attributes
    ----------
    mass_kg : slider mass m [kg], > 0.
    motor_constant_n_per_a : motor constant km [N/A], > 0.
    viscous_friction_ns_per_m : viscous friction d [N s/m], >= 0.
    coulomb_friction_n : Coulomb friction level dc [N], >= 0 (0 = linear plant).
    coulomb_slope_s_per_m : slope of tanh(slope*v) [s/m] (paper: 1000), > 0.
    """

    mass_kg: float = 0.3
    motor_constant_n_per_a: float = 5.7
    viscous_friction_ns_per_m: float = 3.0
    coulomb_friction_n: float = 0.5
    coulomb_slope_s_per_m: float = 1000.0

    def validate(self) -> 'RigidParams':
        """Raise ValueError naming the field if a value is non-finite or out of range."""
        _check_fields(self, frozenset({'viscous_friction_ns_per_m', 'coulomb_friction_n'}))
        return self


@dataclass(frozen=True)
class FlexibleParams:
    """Belt and frame flexibility of the higher-order "true" plant (Table 1).

    Attributes
    ----------
    motor_mass_kg : equivalent translational motor inertia mm [kg], > 0.
    belt_stiffness_n_per_m, belt_damping_ns_per_m : belt kb [N/m] > 0, cb [N s/m] >= 0.
    frame_mass_kg : frame mass mf [kg], > 0.
    frame_stiffness_n_per_m, frame_damping_ns_per_m : frame to ground kf [N/m] > 0,
        cf [N s/m] >= 0.
    """

    motor_mass_kg: float = 1e-5
    belt_stiffness_n_per_m: float = 80e3
    belt_damping_ns_per_m: float = 1.0
    frame_mass_kg: float = 0.8
    frame_stiffness_n_per_m: float = 6e3
    frame_damping_ns_per_m: float = 6.0

    def validate(self) -> 'FlexibleParams':
        """Raise ValueError naming the field if a value is non-finite or out of range."""
        _check_fields(self, frozenset({'belt_damping_ns_per_m', 'frame_damping_ns_per_m'}))
        return self


@dataclass(frozen=True)
class DiscretePlant:
    """Exact ZOH discretization of the linear part over one substep ``h = dt/substeps``.

    x[j+1] = phi @ x[j] + gamma_i * i + gamma_f * (F_c[j] + F_dist[j]).
    """

    phi: np.ndarray
    gamma_i: np.ndarray
    gamma_f: np.ndarray
    c_v: np.ndarray
    c_y: np.ndarray
    dt: float
    substeps: int
    coulomb_friction_n: float
    coulomb_slope_s_per_m: float
    motor_constant_n_per_a: float

    @property
    def h(self) -> float:
        """Substep [s]."""
        return self.dt / self.substeps


class LinearFrictionPlant:
    """Continuous model dx/dt = A x + b_i*i + b_f*F_c + b_dist*F_dist, y = c_y x.

    F_c = -dc*tanh(slope * c_v x) is the Coulomb friction on the slider (N) and
    F_dist an external force on the slider (N); b_dist = b_f except for the
    flexible model, where the friction reacts on the frame and the disturbance
    does not. Build with :meth:`rigid` or
    :meth:`flexible`.
    """

    def __init__(self, a: ArrayLike, b_i: ArrayLike, b_f: ArrayLike, c_v: ArrayLike,
                 c_y: ArrayLike, coulomb_friction_n: float, coulomb_slope_s_per_m: float,
                 motor_constant_n_per_a: float, b_dist: ArrayLike | None = None,
                 rest_direction: ArrayLike | None = None, name: str = 'custom') -> None:
        self.a = np.array(a, dtype=float)
        n = self.a.shape[0]
        if self.a.shape != (n, n):
            raise ValueError(f'A must be square, got shape {self.a.shape}')
        self.b_i = np.array(b_i, dtype=float).reshape(n)
        self.b_f = np.array(b_f, dtype=float).reshape(n)
        self.c_v = np.array(c_v, dtype=float).reshape(n)
        self.c_y = np.array(c_y, dtype=float).reshape(n)
        self.b_dist = (self.b_f.copy() if b_dist is None
                       else np.array(b_dist, dtype=float).reshape(n))
        if rest_direction is None:
            rest_direction = self.c_y / float(self.c_y @ self.c_y)
        self.rest_direction = np.array(rest_direction, dtype=float).reshape(n)
        for label, arr in (('A', self.a), ('b_i', self.b_i), ('b_f', self.b_f),
                           ('b_dist', self.b_dist), ('c_v', self.c_v), ('c_y', self.c_y),
                           ('rest_direction', self.rest_direction)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{label} must be finite')
        self.coulomb_friction_n = float(coulomb_friction_n)
        self.coulomb_slope_s_per_m = float(coulomb_slope_s_per_m)
        self.motor_constant_n_per_a = float(motor_constant_n_per_a)
        self.name = name

    @property
    def n_states(self) -> int:
        return self.a.shape[0]

    @classmethod
    def rigid(cls, params: RigidParams | None = None) -> 'LinearFrictionPlant':
        """Rigid slider, states [v (m/s), x (m)] (paper eq. 4, Coulomb as eq. 1)."""
        p = (params or RigidParams()).validate()
        m, d = p.mass_kg, p.viscous_friction_ns_per_m
        return cls(
            a=[[-d / m, 0.0], [1.0, 0.0]],
            b_i=[p.motor_constant_n_per_a / m, 0.0],
            b_f=[1.0 / m, 0.0],
            c_v=[1.0, 0.0],
            c_y=[0.0, 1.0],
            coulomb_friction_n=p.coulomb_friction_n,
            coulomb_slope_s_per_m=p.coulomb_slope_s_per_m,
            motor_constant_n_per_a=p.motor_constant_n_per_a,
            name='rigid',
        )

    @classmethod
    def flexible(cls, params: RigidParams | None = None,
                 flex: FlexibleParams | None = None) -> 'LinearFrictionPlant':
        """Motor, belt, slider and flexible frame; states
        [v_m, x_m, v_s, x_s, v_f, x_f] (m/s, m; absolute), y = x_s - x_f.
        """
        p = (params or RigidParams()).validate()
        f = (flex or FlexibleParams()).validate()
        m, d, km = p.mass_kg, p.viscous_friction_ns_per_m, p.motor_constant_n_per_a
        mm, kb, cb = f.motor_mass_kg, f.belt_stiffness_n_per_m, f.belt_damping_ns_per_m
        mf, kf, cf = f.frame_mass_kg, f.frame_stiffness_n_per_m, f.frame_damping_ns_per_m
        vm, xm, vs, xs, vf, xf = range(6)
        a = np.zeros((6, 6))
        a[xm, vm] = a[xs, vs] = a[xf, vf] = 1.0
        # motor: km*i - kb*(xm - xs) - cb*(vm - vs)
        a[vm, xm], a[vm, xs], a[vm, vm], a[vm, vs] = -kb / mm, kb / mm, -cb / mm, cb / mm
        # slider: kb*(xm - xs) + cb*(vm - vs) - d*(vs - vf) + F
        a[vs, xm], a[vs, xs] = kb / m, -kb / m
        a[vs, vm], a[vs, vs], a[vs, vf] = cb / m, -(cb + d) / m, d / m
        # frame: -kf*xf - cf*vf - km*i + d*(vs - vf) - F_c
        a[vf, xf], a[vf, vf], a[vf, vs] = -kf / mf, -(cf + d) / mf, d / mf
        b_i = np.zeros(6)
        b_i[vm], b_i[vf] = km / mm, -km / mf
        # Coulomb friction acts between slider and frame (reaction on the frame);
        # the disturbance is an external force on the slider (from the ground).
        b_f = np.zeros(6)
        b_f[vs], b_f[vf] = 1.0 / m, -1.0 / mf
        b_dist = np.zeros(6)
        b_dist[vs] = 1.0 / m
        c_v = np.zeros(6)
        c_v[vs], c_v[vf] = 1.0, -1.0
        c_y = np.zeros(6)
        c_y[xs], c_y[xf] = 1.0, -1.0
        rest = np.zeros(6)
        rest[xm] = rest[xs] = 1.0  # slider and motor moved together: no spring loaded
        return cls(a, b_i, b_f, c_v, c_y, p.coulomb_friction_n, p.coulomb_slope_s_per_m,
                   km, b_dist=b_dist, rest_direction=rest, name='flexible')

    def discretize(self, dt: float, substeps: int = 10) -> DiscretePlant:
        """Exact ZOH of the linear part over ``h = dt/substeps`` [s].

        ``discretise.zoh`` with B = [b_i, b_f, b_dist]; ``gamma_f`` is returned as a
        2-column array (Coulomb input, disturbance input).
        """
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a finite number > 0, got {dt!r}')
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        substeps = int(substeps)
        h = float(dt) / substeps
        b = np.column_stack([self.b_i, self.b_f, self.b_dist])
        phi, gamma = zoh(self.a, b, h)
        return DiscretePlant(
            phi=phi,
            gamma_i=gamma[:, 0].copy(),
            gamma_f=gamma[:, 1:3].copy(),
            c_v=self.c_v.copy(),
            c_y=self.c_y.copy(),
            dt=float(dt),
            substeps=substeps,
            coulomb_friction_n=self.coulomb_friction_n,
            coulomb_slope_s_per_m=self.coulomb_slope_s_per_m,
            motor_constant_n_per_a=self.motor_constant_n_per_a,
        )

    def initial_state(self, position_m: float = 0.0) -> np.ndarray:
        """State at rest with the slider at ``position_m`` on the rail (frame at rest
        at 0, belt unstretched): ``position_m * rest_direction``.
        """
        return float(position_m) * self.rest_direction
