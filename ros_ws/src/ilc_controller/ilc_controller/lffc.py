"""MRAS-based learning feed-forward control (LFFC), pure Python / numpy, no rclpy.

Paper section 3 (after van Amerongen 2006, "An MRAS-based learning feed-forward
controller"): the feed-forward is the inverse of the 2nd-order model of eq. 4,

    u_ff = a_m·r̈ + b_m·ṙ + c_m·tanh(slope·ṙ) + d_m            [A],

with ideal values a_m = m/km [A·s²/m], b_m = d/km [A·s/m], c_m = dc/km [A] and
d_m = −F_dist/km [A] (0 without a constant external force; Table 1: 0.0526,
0.526, 0.0877, 0). The parameters adapt during the motion by the MIT / Lyapunov
gradient rule with the PD output as the learning signal (it is zero when the
feed-forward is perfect),

    θ̇_i = γ_i · φ_i · u_fb,    φ = (r̈/r̈_s, ṙ/ṙ_s, tanh(slope·ṙ), 1),

on normalised regressors (r̈_s, ṙ_s: typical magnitudes of the reference), so the
normalised parameters θ = (a_m·r̈_s, b_m·ṙ_s, c_m, d_m) are all currents [A] and the
gains γ_i [1/s] are of one order. Sign convention: u_fb = Kp·e + Kd·ė > 0 when the
slider lags a move along +x, i.e. when the feed-forward is too small, so a positive
correlation of φ_i with u_fb raises θ_i.

Per-sample use (``ilc_controller.trial_controller.TrialController`` in an LFFC trial,
which pd_controller and the numpy closed loop ``ilc_controller.closed_loop`` both
run; plain Python floats, a few µs a sample)::

    rd_ff, rdd_ff = lffc.reference_inputs(r, r_dot, r_ddot, dt)   # once per trial
    u_ff = lffc.feedforward(rd_ff[n], rdd_ff[n])   # also stores φ(n)
    u    = u_fb + u_ff                             # the trial's Δu is not applied
    lffc.adapt(u_fb, dt)                           # θ += dt·γ·φ(n)·u_fb

The LFFC trial's recorded feed-forward initialises the ILC (paper section 5):
:func:`initial_delta_u_from_lffc`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Mapping

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .ilc import ILCSettings

__all__ = ['LFFCSettings', 'MRASFeedforward', 'ideal_parameters', 'initial_delta_u_from_lffc',
           'PARAMETER_NAMES']

PARAMETER_NAMES = ('a_m', 'b_m', 'c_m', 'd_m')
"""Physical parameters: a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A]."""


@dataclass(frozen=True)
class LFFCSettings:
    """Settings of the MRAS-based LFFC.

    Attributes
    ----------
    gain_acceleration, gain_velocity, gain_coulomb, gain_bias : adaptation gains
        γ_a, γ_b, γ_c, γ_d [1/s] of the normalised parameters, finite and >= 0
        (0 freezes that parameter). Default 10/s, tuned on the default experiment
        (rigid plant, 1 kHz, printer profile, 2 N from 8 s, PD 207.8/4.10): peak |e|
        2.5e-3 m in the first trial, 1.0e-3 m from the second on (paper: < 3e-3 m),
        a 20x margin to the adaptation's stability limit (200/s is stable, 250/s
        diverges, rigid and flexible plant). Higher gains learn faster within a
        trial (30/s: 1.3e-3 m, then 7.8e-4 m) but track the disturbance with the
        bias d_m and leave noisier parameters.
    acceleration_scale_mps2 : r̈_s [m/s²], > 0 (printer profile: peak 14.4 m/s²).
    velocity_scale_mps : ṙ_s [m/s], > 0 (printer profile: peak 0.94 m/s).
    coulomb_slope_s_per_m : slope of tanh(slope·ṙ) [s/m], > 0 (paper eq. 1: 1000).
    initial_a_m, initial_b_m, initial_c_m, initial_d_m : parameters at construction
        and after ``reset_parameters()`` in physical units (see PARAMETER_NAMES),
        finite.
    zoh_average : True (default): the regressors of sample n use the reference's
        averages over the hold interval [t_n, t_n+1], ṙ̄ = (r_n+1 − r_n)/dt and
        r̈̄ = (ṙ_n+1 − ṙ_n)/dt (see :meth:`MRASFeedforward.reference_inputs`): the
        current is held over the interval, so this is the exact ZOH inverse of the
        rigid body, and the parameters converge to m/km, d/km, dc/km. False: the
        sampled ṙ_n, r̈_n (the feed-forward then lags half a sample, which biases
        the learned parameters, b_m by −5 % and c_m by +15 % on the default
        experiment, and leaves a 1e-5 m floor instead of 1e-6 m).
    """

    gain_acceleration: float = 10.0
    gain_velocity: float = 10.0
    gain_coulomb: float = 10.0
    gain_bias: float = 10.0
    acceleration_scale_mps2: float = 10.0
    velocity_scale_mps: float = 1.0
    coulomb_slope_s_per_m: float = 1000.0
    initial_a_m: float = 0.0
    initial_b_m: float = 0.0
    initial_c_m: float = 0.0
    initial_d_m: float = 0.0
    zoh_average: bool = True

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> 'LFFCSettings':
        """Raise ValueError naming the field for a non-finite value, a negative gain or
        a non-positive scale / slope.
        """
        if not isinstance(self.zoh_average, (bool, np.bool_)):
            raise ValueError(f'LFFCSettings.zoh_average must be a bool, got {self.zoh_average!r}')
        for f in fields(self):
            if f.name == 'zoh_average':
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                raise ValueError(f'LFFCSettings.{f.name} must be a number, got {value!r}')
            if not math.isfinite(value):
                raise ValueError(f'LFFCSettings.{f.name} must be finite, got {value!r}')
            if f.name.startswith('gain_') and value < 0.0:
                raise ValueError(f'LFFCSettings.{f.name} must be >= 0, got {value!r}')
            if f.name.endswith(('_scale_mps2', '_scale_mps', '_slope_s_per_m')) and value <= 0.0:
                raise ValueError(f'LFFCSettings.{f.name} must be > 0, got {value!r}')
        return self

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """(γ_a, γ_b, γ_c, γ_d) [1/s]."""
        return (float(self.gain_acceleration), float(self.gain_velocity),
                float(self.gain_coulomb), float(self.gain_bias))

    @property
    def initial_parameters(self) -> tuple[float, float, float, float]:
        """(a_m, b_m, c_m, d_m) at reset, physical units."""
        return (float(self.initial_a_m), float(self.initial_b_m), float(self.initial_c_m),
                float(self.initial_d_m))


def ideal_parameters(mass_kg: float, motor_constant_n_per_a: float,
                     viscous_friction_ns_per_m: float, coulomb_friction_n: float,
                     constant_force_n: float = 0.0) -> tuple[float, float, float, float]:
    """Ideal (a_m, b_m, c_m, d_m) = (m/km, d/km, dc/km, −F/km) of the 2nd-order model
    (eq. 4) for a constant external force F [N] on the slider (positive along +x).
    """
    km = float(motor_constant_n_per_a)
    if not (math.isfinite(km) and km > 0.0):
        raise ValueError('motor_constant_n_per_a must be finite and > 0, '
                         f'got {motor_constant_n_per_a!r}')
    return (float(mass_kg) / km, float(viscous_friction_ns_per_m) / km,
            float(coulomb_friction_n) / km, -float(constant_force_n) / km)


class MRASFeedforward:
    """Per-sample MRAS-based learning feed-forward (state: four parameters).

    Parameters
    ----------
    settings : gains, regressor scales, initial parameters.

    Notes
    -----
    ``feedforward`` evaluates u_ff with the current parameters and keeps the
    regressor φ(n); ``adapt(u_fb, dt)`` then integrates θ̇ = γ·φ(n)·u_fb over dt
    (forward Euler, the parameters of sample n+1). Parameters persist across trials
    (the LFFC learns during every trial); ``reset_parameters`` goes back to the
    initial values.
    """

    __slots__ = ('settings', '_g0', '_g1', '_g2', '_g3', '_t0', '_t1', '_t2', '_t3',
                 '_f0', '_f1', '_f2', '_inv_as', '_inv_vs', '_slope', '_as', '_vs')

    def __init__(self, settings: LFFCSettings | None = None) -> None:
        self.settings = (settings or LFFCSettings()).validate()
        s = self.settings
        self._g0, self._g1, self._g2, self._g3 = s.gains
        self._as = float(s.acceleration_scale_mps2)
        self._vs = float(s.velocity_scale_mps)
        self._inv_as = 1.0 / self._as
        self._inv_vs = 1.0 / self._vs
        self._slope = float(s.coulomb_slope_s_per_m)
        self.reset_parameters()

    # ------------------------------------------------------------------ hot path
    def feedforward(self, r_dot_mps: float, r_ddot_mps2: float) -> float:
        """u_ff [A] for the reference velocity ṙ [m/s] and acceleration r̈ [m/s²] of
        the current sample; stores the regressor for the next ``adapt``.
        """
        f0 = r_ddot_mps2 * self._inv_as
        f1 = r_dot_mps * self._inv_vs
        f2 = math.tanh(self._slope * r_dot_mps)
        self._f0, self._f1, self._f2 = f0, f1, f2
        return self._t0 * f0 + self._t1 * f1 + self._t2 * f2 + self._t3

    def adapt(self, u_fb_a: float, dt: float) -> None:
        """θ += dt·γ·φ·u_fb with the regressor of the last ``feedforward`` call;
        ``u_fb_a`` is the PD output [A] of that sample, ``dt`` [s] the sample time.
        """
        k = dt * u_fb_a
        self._t0 += self._g0 * self._f0 * k
        self._t1 += self._g1 * self._f1 * k
        self._t2 += self._g2 * self._f2 * k
        self._t3 += self._g3 * k

    # ------------------------------------------------------------------ state
    @property
    def parameters(self) -> tuple[float, float, float, float]:
        """(a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A]) in physical units."""
        return (self._t0 * self._inv_as, self._t1 * self._inv_vs, self._t2, self._t3)

    @property
    def normalized_parameters(self) -> tuple[float, float, float, float]:
        """θ = (a_m·r̈_s, b_m·ṙ_s, c_m, d_m), all in A."""
        return (self._t0, self._t1, self._t2, self._t3)

    def set_parameters(self, a_m: float, b_m: float, c_m: float, d_m: float) -> None:
        """Set the parameters in physical units (finite; ValueError otherwise)."""
        values = (float(a_m), float(b_m), float(c_m), float(d_m))
        for name, v in zip(PARAMETER_NAMES, values):
            if not math.isfinite(v):
                raise ValueError(f'LFFC parameter {name} must be finite, got {v!r}')
        self._t0, self._t1, self._t2, self._t3 = (values[0] * self._as, values[1] * self._vs,
                                                  values[2], values[3])

    def restore_normalized_parameters(self, theta: tuple[float, float, float, float]) -> None:
        """Set θ exactly (the values :attr:`normalized_parameters` gave, in A): a rerun
        of a trial starts bit for bit from its start-of-trial parameters.
        """
        self._t0, self._t1, self._t2, self._t3 = (float(t) for t in theta)

    def reset_parameters(self) -> None:
        """Back to the initial parameters of the settings; clears the stored regressor."""
        self.set_parameters(*self.settings.initial_parameters)
        self._f0 = self._f1 = self._f2 = 0.0

    def reference_inputs(self, position_m: np.ndarray, velocity_mps: np.ndarray,
                         acceleration_mps2: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The (ṙ, r̈) to pass to ``feedforward`` at every sample of a trial [m/s, m/s²].

        With ``settings.zoh_average`` the hold-interval averages ṙ̄_n = (r_n+1 − r_n)/dt,
        r̈̄_n = (ṙ_n+1 − ṙ_n)/dt (the last sample uses its own ṙ, r̈); otherwise copies
        of the sampled velocity and acceleration. Compute once per trial (O(N)).
        """
        r = np.asarray(position_m, dtype=float)
        rd = np.asarray(velocity_mps, dtype=float)
        rdd = np.asarray(acceleration_mps2, dtype=float)
        if not (r.ndim == 1 and r.shape == rd.shape == rdd.shape and r.size > 0):
            raise ValueError('position, velocity and acceleration must be non-empty 1-D arrays '
                             'of equal length')
        if not self.settings.zoh_average:
            return rd.copy(), rdd.copy()
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt!r}')
        rd_ff = np.empty_like(rd)
        rdd_ff = np.empty_like(rdd)
        rd_ff[:-1] = np.diff(r) / dt
        rdd_ff[:-1] = np.diff(rd) / dt
        rd_ff[-1], rdd_ff[-1] = rd[-1], rdd[-1]
        return rd_ff, rdd_ff

    def feedforward_array(self, r_dot_mps: np.ndarray, r_ddot_mps2: np.ndarray) -> np.ndarray:
        """u_ff [A] for arrays of (ṙ, r̈) (e.g. from ``reference_inputs``) with the
        current (frozen) parameters.
        """
        rd = np.asarray(r_dot_mps, dtype=float)
        rdd = np.asarray(r_ddot_mps2, dtype=float)
        a, b, c, d = self.parameters
        return a * rdd + b * rd + c * np.tanh(self._slope * rd) + d

    def __repr__(self) -> str:
        a, b, c, d = self.parameters
        return f'MRASFeedforward(a_m={a:.6g}, b_m={b:.6g}, c_m={c:.6g}, d_m={d:.6g})'


def initial_delta_u_from_lffc(trial: Mapping[str, np.ndarray],
                              settings: 'ILCSettings | None' = None,
                              dt: float | None = None) -> np.ndarray:
    """The ILC's initial feed-forward Δu from an LFFC trial (paper section 5) [A].

    Parameters
    ----------
    trial : the LFFC trial's signals (``ilc_controller.closed_loop.simulate_closed_loop(...,
        lffc=...)`` or trial_data): ``u_ff`` is the feed-forward applied (the LFFC
        output u_lffc), recorded per sample.
    settings : None: return the recorded feed-forward itself, Δu_1 = u_ff (the
        next trial, without LFFC, starts where the LFFC ended). An
        ``ilc.ILCSettings``: also apply one learning step, taking the LFFC trial as
        trial 0 of the ILC with Δu_0 = u_ff: Δu_1 = Q(u_ff + L·s) with s the trial's
        learning signal (needs ``dt``).
    dt : sample time [s] (only with ``settings``).
    """
    u_ff = np.asarray(trial['u_ff'], dtype=float)
    if u_ff.ndim != 1 or u_ff.size == 0 or not np.all(np.isfinite(u_ff)):
        raise ValueError('trial["u_ff"] must be a non-empty finite 1-D array')
    if settings is None:
        return u_ff.copy()
    from .laws.pd_type import PDTypeLaw  # local import: keep this module importable alone
    if dt is None:
        raise ValueError('dt is needed to apply a learning step')
    return PDTypeLaw(settings, dt).update(u_ff, trial)
