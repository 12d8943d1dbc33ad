"""Plant models of the belt-driven slider and the per-sample lockstep simulator.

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

``SliderSimulation`` is the plant of one axis, ``MultiAxisSimulation`` n of them (one
per joint, each with its own parameters, noise and disturbances) with an optional
force coupling between the axes: the plant of slider_sim's node and of the numpy
closed loop (``ilc_controller.closed_loop``, the controller side being
pd_controller's own ``TrialController``); this package does not depend on
ilc_controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Protocol

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

__all__ = [
    'RigidParams',
    'FlexibleParams',
    'Disturbance',
    'VaryingDisturbance',
    'LinearFrictionPlant',
    'DiscretePlant',
    'SliderSimulation',
    'MultiAxisSimulation',
    'coupling_problems',
]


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
class Disturbance:
    """Repeating step force on the slider [N], positive along +x, from ``start_s``
    (time from the trial's start) to the end of the trial.
    """

    force_n: float = 2.0
    start_s: float = 8.0

    def __post_init__(self) -> None:
        for name in ('force_n', 'start_s'):
            value = getattr(self, name)
            if (not isinstance(value, (int, float, np.floating, np.integer))
                    or not math.isfinite(value)):
                raise ValueError(f'Disturbance.{name} must be a finite number, got {value!r}')
        if self.start_s < 0.0:
            raise ValueError(f'Disturbance.start_s must be >= 0, got {self.start_s!r}')

    def force_at(self, t: float) -> float:
        """Disturbance force [N] at time ``t`` [s] from the trial's start."""
        return float(self.force_n) if t >= self.start_s else 0.0


@dataclass(frozen=True)
class VaryingDisturbance:
    """Disturbances that change from trial to trial (all off by default).

    Trial k draws its own realisation from RNGs seeded with (seed, k, stream), so a
    run is reproducible and the parts are independent of each other:

    * random step (stream 1): the nominal :class:`Disturbance` of trial k becomes a
      step of ``force_n + U(-force_spread_n, +force_spread_n)`` [N] starting at
      ``start_s + U(-start_spread_s, +start_spread_s)`` [s] (uniform draws; with a
      spread of 0 the nominal value is kept exactly, without a draw). A nominal
      force of 0 with a spread gives a step of random size and sign "instead of"
      the nominal one.
    * band-limited force (stream 2): white Gaussian noise through a digital
      Butterworth low-pass of order ``noise_order`` and -3 dB cutoff
      ``noise_bandwidth_hz`` [Hz], scaled so that its stationary standard deviation is
      ``noise_std_n`` [N]; one value per sample, held over the sample's substeps. The
      filter runs through a warm-up of 10 time constants first, so the force is
      stationary from t = 0.

    Attributes
    ----------
    force_spread_n : half-width of the step size's uniform spread [N], >= 0.
    start_spread_s : half-width of the step start's uniform spread [s], >= 0 (the
        simulator requires start_spread_s <= the nominal start_s).
    noise_std_n : standard deviation of the band-limited force [N], >= 0 (0 = off).
    noise_bandwidth_hz : its -3 dB cutoff [Hz], > 0 (below the Nyquist rate 0.5/dt).
    noise_order : Butterworth order, 1 .. 8.
    seed : RNG seed; trial k uses (seed, k, 1) for the step, (seed, k, 2) for the force.
    """

    force_spread_n: float = 0.0
    start_spread_s: float = 0.0
    noise_std_n: float = 0.0
    noise_bandwidth_hz: float = 10.0
    noise_order: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('force_spread_n', 'start_spread_s', 'noise_std_n', 'noise_bandwidth_hz'):
            value = getattr(self, name)
            if (not isinstance(value, (int, float, np.floating, np.integer))
                    or not math.isfinite(value)):
                raise ValueError(f'VaryingDisturbance.{name} must be a finite number, '
                                 f'got {value!r}')
            if value < 0.0:
                raise ValueError(f'VaryingDisturbance.{name} must be >= 0, got {value!r}')
        if self.noise_bandwidth_hz <= 0.0:
            raise ValueError(f'VaryingDisturbance.noise_bandwidth_hz must be > 0, '
                             f'got {self.noise_bandwidth_hz!r}')
        if int(self.noise_order) != self.noise_order or not 1 <= self.noise_order <= 8:
            raise ValueError(f'VaryingDisturbance.noise_order must be an integer 1 .. 8, '
                             f'got {self.noise_order!r}')
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f'VaryingDisturbance.seed must be an integer >= 0, got {self.seed!r}')

    @property
    def random_step(self) -> bool:
        """True if the step's size or start varies per trial."""
        return self.force_spread_n > 0.0 or self.start_spread_s > 0.0

    @property
    def band_limited(self) -> bool:
        """True if the band-limited random force is on."""
        return self.noise_std_n > 0.0

    def check(self, dt: float, nominal: _ForceSource | None) -> None:
        """Raise ValueError if the knobs do not fit sample time ``dt`` [s] and the
        nominal step (cutoff below Nyquist; the step cannot start before t = 0).
        """
        if self.band_limited and not self.noise_bandwidth_hz < 0.5 / dt:
            raise ValueError(f'VaryingDisturbance.noise_bandwidth_hz = {self.noise_bandwidth_hz!r} '
                             f'Hz must be below the Nyquist rate 0.5/dt = {0.5 / dt!r} Hz')
        start = nominal.start_s if isinstance(nominal, Disturbance) else 0.0
        if self.start_spread_s > start:
            raise ValueError(f'VaryingDisturbance.start_spread_s = {self.start_spread_s!r} s must '
                             f'be <= the nominal step start {start!r} s (a step cannot start '
                             'before the trial)')

    def step_for_trial(self, nominal: _ForceSource | None, trial: int,
                       joint: int = 0) -> _ForceSource | None:
        """The step of trial ``trial`` (the nominal one if the step does not vary);
        ``joint`` > 0 (joint index in a :class:`MultiAxisSimulation`) draws from
        (seed, trial, 1, joint) instead of (seed, trial, 1).
        """
        if not self.random_step:
            return nominal
        base = nominal if isinstance(nominal, Disturbance) else Disturbance(0.0, 0.0)
        rng = np.random.default_rng(_seed_key(self.seed, trial, 1, joint))
        a, b = rng.uniform(-1.0, 1.0, 2).tolist()
        force = base.force_n + a * self.force_spread_n if self.force_spread_n > 0 else base.force_n
        start = base.start_s + b * self.start_spread_s if self.start_spread_s > 0 else base.start_s
        return Disturbance(float(force), max(0.0, float(start)))

    def band_force(self, trial: int, dt: float, joint: int = 0) -> '_BandForce':
        """Generator of the band-limited force of trial ``trial`` at sample time ``dt``
        [s]; ``joint`` > 0 draws from (seed, trial, 2, joint) instead of (seed, trial, 2).
        """
        return _BandForce(self, int(trial), float(dt), int(joint))


class _BandForce:
    """Band-limited force samples of one trial (see :class:`VaryingDisturbance`),
    produced in chunks of ``CHUNK`` samples; the first chunk is made at creation
    (trial reset), later ones only for trials longer than CHUNK*dt. The filter
    state carries over between chunks, so the values do not depend on the chunking.
    """

    CHUNK = 16384

    def __init__(self, spec: VaryingDisturbance, trial: int, dt: float, joint: int = 0) -> None:
        import scipy.signal
        z, p, k = scipy.signal.butter(int(spec.noise_order), spec.noise_bandwidth_hz,
                                      fs=1.0 / dt, output='zpk')
        self._sos = scipy.signal.zpk2sos(z, p, k)
        a, b, c, d = scipy.signal.zpk2ss(z, p, k)
        # stationary output variance for unit white input: C P C' + D², P = A P A' + B B'
        var = float((c @ scipy.linalg.solve_discrete_lyapunov(a, b @ b.T) @ c.T)[0, 0]
                    + d[0, 0] ** 2)
        self._scale = spec.noise_std_n / math.sqrt(var)
        self._rng = np.random.default_rng(_seed_key(spec.seed, trial, 2, joint))
        self._zi = np.zeros((self._sos.shape[0], 2))
        warmup = int(math.ceil(10.0 / (2.0 * math.pi * spec.noise_bandwidth_hz * dt)))
        self._filter(warmup)
        self.values: list[float] = []
        self.extend()

    def _filter(self, n: int) -> np.ndarray:
        import scipy.signal
        y, self._zi = scipy.signal.sosfilt(self._sos, self._rng.standard_normal(n), zi=self._zi)
        return y * self._scale

    def extend(self) -> None:
        """Append the next CHUNK samples [N]."""
        self.values.extend(self._filter(self.CHUNK).tolist())

    def at(self, n: int) -> float:
        """Force [N] of sample n."""
        while n >= len(self.values):
            self.extend()
        return self.values[n]


def _seed_key(seed: int, trial: int, *stream: int) -> list[int]:
    """RNG seed sequence [seed, trial, *stream], the last stream entry (the joint
    index) left out when it is 0, so joint 0 draws exactly what one joint drew before
    several joints existed.
    """
    key = [int(seed), int(trial), *(int(s) for s in stream)]
    if stream and key[-1] == 0:
        key.pop()
    return key


class _ForceSource(Protocol):  # anything with force_at(t) can be a disturbance
    def force_at(self, t: float) -> float: ...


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

        Uses ``expm([[A, B], [0, 0]] h) = [[Phi, Gamma], [0, I]]`` with
        B = [b_i, b_f, b_dist]; ``gamma_f`` is returned as a 2-column array
        (Coulomb input, disturbance input).
        """
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a finite number > 0, got {dt!r}')
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        substeps = int(substeps)
        h = float(dt) / substeps
        n = self.n_states
        b = np.column_stack([self.b_i, self.b_f, self.b_dist])
        aug = np.zeros((n + 3, n + 3))
        aug[:n, :n] = self.a
        aug[:n, n:] = b
        e = scipy.linalg.expm(aug * h)
        return DiscretePlant(
            phi=e[:n, :n].copy(),
            gamma_i=e[:n, n].copy(),
            gamma_f=e[:n, n + 1:n + 3].copy(),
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


class SliderSimulation:
    """Per-sample simulator of a :class:`LinearFrictionPlant` (lockstep).

    Parameters
    ----------
    plant : the continuous model.
    dt : sample time [s].
    substeps : ZOH substeps per sample (Coulomb and disturbance held per substep).
    disturbance : force on the slider [N] as a function of trial time (``force_at``).
    noise_std_m : standard deviation of white measurement noise on the position [m]
        (the velocity is measured without noise).
    noise_seed : the noise RNG of trial k is seeded with (noise_seed, k).
    current_limit_a : saturation |i| <= limit [A] (inf = none).
    initial_position_m : position at rest at every reset [m].
    varying : disturbances that change from trial to trial (:class:`VaryingDisturbance`:
        random step size and start, band-limited random force), realised at every
        ``reset(trial)``; None = only the repeating ``disturbance``.
    joint_index : index j of this axis in a :class:`MultiAxisSimulation` (0 = alone).
        Joint j > 0 seeds its noise with (noise_seed, k, 0, j) and its varying
        disturbance with (seed, k, 1, j) / (seed, k, 2, j), so equal seeds on two
        joints still give independent draws; joint 0 draws as a lone axis.

    Attributes
    ----------
    n : current sample index (0 after ``reset``).
    time_s : n*dt [s].
    last_force_n : km*i applied during the previous step [N] (0 after reset).
    """

    _NOISE_CHUNK = 4096

    def __init__(self, plant: LinearFrictionPlant, dt: float, substeps: int = 10,
                 disturbance: _ForceSource | None = None, noise_std_m: float = 0.0,
                 noise_seed: int = 0, current_limit_a: float = math.inf,
                 initial_position_m: float = 0.0,
                 varying: VaryingDisturbance | None = None, joint_index: int = 0) -> None:
        if not (math.isfinite(noise_std_m) and noise_std_m >= 0.0):
            raise ValueError(f'noise_std_m must be finite and >= 0, got {noise_std_m!r}')
        if math.isnan(current_limit_a) or current_limit_a <= 0.0:
            raise ValueError(f'current_limit_a must be > 0 (inf = none), got {current_limit_a!r}')
        if not math.isfinite(initial_position_m):
            raise ValueError(f'initial_position_m must be finite, got {initial_position_m!r}')
        self.plant = plant
        self.disc = plant.discretize(dt, substeps)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.disturbance = disturbance
        if varying is not None:
            if not isinstance(disturbance, (Disturbance, type(None))) and varying.random_step:
                raise ValueError('a random step needs a Disturbance (step) as the nominal '
                                 f'disturbance, got {type(disturbance).__name__}')
            varying.check(self.dt, disturbance)
        self.varying = varying
        self.noise_std_m = float(noise_std_m)
        self.noise_seed = int(noise_seed)
        self.current_limit_a = float(current_limit_a)
        self.initial_position_m = float(initial_position_m)
        if int(joint_index) != joint_index or joint_index < 0:
            raise ValueError(f'joint_index must be an integer >= 0, got {joint_index!r}')
        self.joint_index = int(joint_index)
        self._x0 = plant.initial_state(self.initial_position_m)
        d = self.disc
        self._h = d.h
        self._dc = d.coulomb_friction_n
        self._slope = d.coulomb_slope_s_per_m
        self._km = d.motor_constant_n_per_a
        self._rigid = (plant.n_states == 2 and plant.c_v.tolist() == [1.0, 0.0]
                       and plant.c_y.tolist() == [0.0, 1.0])
        if self._rigid:
            # Plain Python floats: far cheaper than numpy ops on 2-vectors.
            (self._p00, self._p01), (self._p10, self._p11) = d.phi.tolist()
            self._gi0, self._gi1 = d.gamma_i.tolist()
            (self._gc0, self._gd0), (self._gc1, self._gd1) = d.gamma_f.tolist()
        else:
            self._precompute_convolution()
        self.reset(0)

    # ------------------------------------------------------------------ API
    def reset(self, trial: int = 0) -> None:
        """Back to rest at the initial position, n = 0; reseed the noise with
        (noise_seed, trial); realise the varying disturbance of this trial.
        """
        self.trial = int(trial)
        varying = self.varying
        if varying is None:
            self._dist_k = self.disturbance
            self._band = None
        else:
            self._dist_k = varying.step_for_trial(self.disturbance, self.trial,
                                                  self.joint_index)
            self._band = (varying.band_force(self.trial, self.dt, self.joint_index)
                          if varying.band_limited else None)
        self.n = 0
        self.last_force_n = 0.0
        self.last_current_a = 0.0
        x = self._x0.copy()
        if self._rigid:
            self._v, self._x = float(x[0]), float(x[1])
        else:
            self._state = x
            self._y, self._vr = (self._out @ x).tolist()
        key = ([self.noise_seed, self.trial] if not self.joint_index else
               [self.noise_seed, self.trial, 0, self.joint_index])
        self._rng = np.random.default_rng(key) if self.noise_std_m > 0 else None
        self._noise_buf: list[float] = []
        self._noise_idx = 0
        self._noise_now = self._next_noise()

    def trial_disturbance(self) -> _ForceSource | None:
        """The step disturbance of the current trial (after ``reset``)."""
        return self._dist_k

    def band_force_n(self, n_samples: int) -> np.ndarray:
        """Band-limited force [N] of samples 0 .. n_samples-1 of the current trial
        (zeros if it is off).
        """
        if self._band is None:
            return np.zeros(int(n_samples))
        return np.array([self._band.at(n) for n in range(int(n_samples))])

    @property
    def time_s(self) -> float:
        """Trial time of the current sample, n*dt [s]."""
        return self.n * self.dt

    @property
    def state(self) -> np.ndarray:
        """Copy of the plant state vector (see LinearFrictionPlant)."""
        if self._rigid:
            return np.array([self._v, self._x])
        return self._state.copy()

    def true_output(self) -> tuple[float, float]:
        """Noise-free (position [m], velocity [m/s]) of the slider on the rail."""
        if self._rigid:
            return self._x, self._v
        return self._y, self._vr

    def measurement(self) -> tuple[float, float]:
        """Measured (position [m], velocity [m/s]) at the current sample n; position
        includes the measurement noise. Repeated calls give the same values.
        """
        y, v = self.true_output()
        return y + self._noise_now, v

    def step(self, current_a: float, external_force_n: float = 0.0) -> None:
        """Apply motor current ``current_a`` [A] (saturated at ±current_limit_a) over
        one sample, n += 1. Raises ValueError for a non-finite current.

        ``external_force_n`` [N]: a further force on the slider (where the disturbance
        acts), held over the sample (:class:`MultiAxisSimulation`'s coupling); 0 runs
        the code of a lone axis.
        """
        i = float(current_a)
        if not math.isfinite(i):
            raise ValueError(f'motor current must be finite, got {current_a!r}')
        lim = self.current_limit_a
        if i > lim:
            i = lim
        elif i < -lim:
            i = -lim
        dist = self._dist_k
        band = self._band
        t0 = self.n * self.dt
        h = self._h
        dc, slope = self._dc, self._slope
        tanh = math.tanh
        if self._rigid:
            v, x = self._v, self._x
            p00, p01, p10, p11 = self._p00, self._p01, self._p10, self._p11
            gc0, gc1, gd0, gd1 = self._gc0, self._gc1, self._gd0, self._gd1
            ui0, ui1 = self._gi0 * i, self._gi1 * i
            if band is not None or external_force_n:  # forces held over the sample
                if band is None:
                    fb = float(external_force_n)
                elif external_force_n:
                    fb = band.at(self.n) + float(external_force_n)
                else:
                    fb = band.at(self.n)
                for j in range(self.substeps):
                    fc = -dc * tanh(slope * v)
                    fd = fb if dist is None else dist.force_at(t0 + j * h) + fb
                    v, x = (p00 * v + p01 * x + ui0 + gc0 * fc + gd0 * fd,
                            p10 * v + p11 * x + ui1 + gc1 * fc + gd1 * fd)
            elif dist is None:
                for _ in range(self.substeps):
                    fc = -dc * tanh(slope * v)
                    v, x = (p00 * v + p01 * x + ui0 + gc0 * fc,
                            p10 * v + p11 * x + ui1 + gc1 * fc)
            else:
                for j in range(self.substeps):
                    fc = -dc * tanh(slope * v)
                    fd = dist.force_at(t0 + j * h)
                    v, x = (p00 * v + p01 * x + ui0 + gc0 * fc + gd0 * fd,
                            p10 * v + p11 * x + ui1 + gc1 * fc + gd1 * fd)
            self._v, self._x = v, x
        else:
            # Same arithmetic as the per-substep recursion
            #   x[j+1] = phi x[j] + gamma_i i + gamma_c F_c[j] + gamma_d F_d[j],
            # but with the free response and the impulse responses precomputed:
            # per sample two matrix-vector products plus a scalar loop over the
            # substeps for the (sequential) Coulomb force.
            x0 = self._state
            nsub = self.substeps
            vrel = (self._mv @ x0 + self._wi * i).tolist()
            hc, hd = self._hc, self._hd
            fcs = [0.0] * nsub
            fds = [0.0] * nsub
            any_fd = False
            held = band is not None or external_force_n  # forces held over the sample
            if dist is not None or held:
                fb = 0.0 if band is None else band.at(self.n)
                if external_force_n:
                    fb += float(external_force_n)
                for j in range(nsub):
                    f = fb if dist is None else dist.force_at(t0 + j * h)
                    if held and dist is not None:
                        f += fb
                    if f:
                        fds[j] = f
                        any_fd = True
                if any_fd:
                    for m in range(nsub):
                        f = fds[m]
                        if f:
                            for j in range(m + 1, nsub):
                                vrel[j] += hd[j - 1 - m] * f
            if dc:
                for m in range(nsub):
                    f = -dc * tanh(slope * vrel[m])
                    fcs[m] = f
                    for j in range(m + 1, nsub):
                        vrel[j] += hc[j - 1 - m] * f
            s = self._phi_s @ x0 + self._gi_s * i
            if dc:
                s += self._cc @ fcs
            if any_fd:
                s += self._cd @ fds
            self._state = s
            self._y, self._vr = (self._out @ s).tolist()
        self.last_current_a = i
        self.last_force_n = self._km * i
        self.n += 1
        self._noise_now = self._next_noise()

    # ------------------------------------------------------------ internals
    def _precompute_convolution(self) -> None:
        d = self.disc
        nsub, n = self.substeps, self.plant.n_states
        powers = [np.eye(n)]
        for _ in range(nsub):
            powers.append(d.phi @ powers[-1])
        gi, gc, gd, cv = d.gamma_i, d.gamma_f[:, 0], d.gamma_f[:, 1], d.c_v
        # velocity seen by the Coulomb term at substep j (before its force)
        self._mv = np.array([cv @ powers[j] for j in range(nsub)])
        acc = np.zeros(n)
        wi = []
        for j in range(nsub):
            wi.append(float(cv @ acc))
            acc = acc + powers[j] @ gi
        self._wi = np.array(wi)
        self._hc = [float(cv @ powers[k] @ gc) for k in range(nsub)]
        self._hd = [float(cv @ powers[k] @ gd) for k in range(nsub)]
        # state at the end of the sample
        self._phi_s = powers[nsub]
        self._gi_s = acc
        self._cc = np.column_stack([powers[nsub - 1 - m] @ gc for m in range(nsub)])
        self._cd = np.column_stack([powers[nsub - 1 - m] @ gd for m in range(nsub)])
        self._out = np.vstack([d.c_y, d.c_v])

    def _next_noise(self) -> float:
        if self._rng is None:
            return 0.0
        if self._noise_idx >= len(self._noise_buf):
            noise = self._rng.standard_normal(self._NOISE_CHUNK) * self.noise_std_m
            self._noise_buf = noise.tolist()
            self._noise_idx = 0
        value = self._noise_buf[self._noise_idx]
        self._noise_idx += 1
        return value


def coupling_problems(coupling: ArrayLike, n_joints: int) -> list[str]:
    """Why ``coupling`` cannot be the force coupling of ``n_joints`` joints (empty =
    fine): n×n (nested or flat row-major, n² values), finite, zero diagonal.
    """
    try:
        c = np.asarray(coupling, dtype=np.float64)
    except (TypeError, ValueError):
        return [f'force_coupling = {coupling!r}: not a matrix of numbers']
    n = int(n_joints)
    if c.size != n * n or (c.ndim == 2 and c.shape != (n, n)) or c.ndim > 2:
        return [f'force_coupling has {c.size} value(s) (shape {c.shape}); {n} joint(s) need '
                f'a {n}x{n} matrix, {n * n} values row-major (entry (i, j) = fraction of '
                "joint j's motor force acting on joint i)"]
    c = c.reshape(n, n)
    if not np.all(np.isfinite(c)):
        return [f'force_coupling = {c.ravel().tolist()!r} holds non-finite values']
    diag = np.flatnonzero(np.diag(c))
    if diag.size:
        i = int(diag[0])
        return [f'force_coupling entry ({i}, {i}) = {float(c[i, i])!r}: the diagonal must be 0 '
                "(a joint's own motor force is its motor constant's business)"]
    return []


class MultiAxisSimulation:
    """n axes in lockstep: one :class:`SliderSimulation` per joint plus an optional
    force coupling between them.

    Coupling (a physical force, not a signal): entry (i, j) of ``force_coupling`` (n×n,
    zero diagonal) is the fraction of joint j's motor force km_j·i_j (after joint j's
    current limit) that acts on joint i's slider, as an external force (where the
    disturbance acts), held over the sample with the currents (exact under ZOH for the
    linear part, as the disturbance). Example: an XY gantry whose Y rail is out of
    square with X by an angle θ pushes the Y carriage with sin θ of the X motor's
    force and vice versa, ``[[0, sin θ], [sin θ, 0]]`` (the cos θ ≈ 1 − θ²/2 left on
    each axis belongs in its own motor constant). Joint i's motor force ``last_force_n``
    is its own km_i·i_i only.

    Each joint keeps its own parameters, disturbance, noise and current limit; joint j
    is built with ``joint_index=j`` (see :class:`SliderSimulation`): with equal seeds,
    joint 0 draws what a lone axis draws and joint j > 0 draws from streams that append
    j, so the joints' noises are independent. One joint without coupling gives exactly
    (bit for bit) what its :class:`SliderSimulation` gives alone.

    Parameters
    ----------
    joints : one SliderSimulation per joint, all with the same dt.
    joint_names : the joints' names, in order (distinct).
    force_coupling : n×n fractions (nested or n² values row-major); None or all zero
        = no coupling.

    Attributes
    ----------
    dt, n_joints, joint_names, joints, force_coupling ((n, n) array or None), n,
    time_s; ``last_force_n`` / ``last_current_a``: (n,) arrays of the previous step.
    """

    def __init__(self, joints: 'list[SliderSimulation] | tuple[SliderSimulation, ...]',
                 joint_names: 'list[str] | tuple[str, ...]',
                 force_coupling: ArrayLike | None = None) -> None:
        joints = tuple(joints)
        names = tuple(str(n) for n in joint_names)
        if not joints or len(joints) != len(names):
            raise ValueError(f'{len(joints)} simulation(s) for joint_names {list(names)}: '
                             'give one SliderSimulation per joint')
        if len(set(names)) != len(names):
            raise ValueError(f'joint_names {list(names)}: a joint is named twice')
        dts = {j.dt for j in joints}
        if len(dts) != 1:
            raise ValueError(f'the joints have different sample times {sorted(dts)} s')
        self.joints = joints
        self.joint_names = names
        self.n_joints = len(joints)
        self.dt = joints[0].dt
        self.force_coupling: np.ndarray | None = None
        if force_coupling is not None and np.size(force_coupling):
            problems = coupling_problems(force_coupling, self.n_joints)
            if problems:
                raise ValueError(problems[0])
            c = np.asarray(force_coupling, dtype=np.float64).reshape(self.n_joints,
                                                                     self.n_joints)
            if np.any(c):
                self.force_coupling = c
        self._single = joints[0] if self.n_joints == 1 else None
        self._limits = [j.current_limit_a for j in joints]
        self._kms = [j._km for j in joints]
        self._rows = (None if self.force_coupling is None else
                      [[(k, float(c)) for k, c in enumerate(row) if c]
                       for row in self.force_coupling.tolist()])

    def reset(self, trial: int = 0) -> None:
        """Every joint to rest at its initial position, n = 0 (see SliderSimulation)."""
        for j in self.joints:
            j.reset(trial)

    @property
    def n(self) -> int:
        """Current sample index (0 after ``reset``)."""
        return self.joints[0].n

    @property
    def trial(self) -> int:
        return self.joints[0].trial

    @property
    def time_s(self) -> float:
        """Trial time of the current sample, n*dt [s]."""
        return self.joints[0].time_s

    @property
    def last_force_n(self) -> np.ndarray:
        """Each joint's own motor force km·i of the previous step [N], (n,)."""
        return np.array([j.last_force_n for j in self.joints])

    @property
    def last_current_a(self) -> np.ndarray:
        """Each joint's motor current of the previous step after its limit [A], (n,)."""
        return np.array([j.last_current_a for j in self.joints])

    def measurement(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (positions [m], velocities [m/s]) of every joint at sample n, (n,)
        each; positions include each joint's measurement noise.
        """
        if self._single is not None:
            y, v = self._single.measurement()
            return np.array([y]), np.array([v])
        yv = [j.measurement() for j in self.joints]
        return np.array([p[0] for p in yv]), np.array([p[1] for p in yv])

    def sample(self) -> tuple[list[float], list[float], list[float]]:
        """What a state message carries, as plain lists (cheaper than arrays on the
        node's per-sample path): measured positions [m], velocities [m/s] (as
        :meth:`measurement`) and the motor forces of the previous step [N] (as
        ``last_force_n``).
        """
        single = self._single
        if single is not None:
            y, v = single.measurement()
            return [y], [v], [single.last_force_n]
        yv = [j.measurement() for j in self.joints]
        return ([p[0] for p in yv], [p[1] for p in yv],
                [j.last_force_n for j in self.joints])

    def true_output(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free (positions [m], velocities [m/s]) of every joint, (n,) each."""
        yv = [j.true_output() for j in self.joints]
        return np.array([p[0] for p in yv]), np.array([p[1] for p in yv])

    def step(self, currents_a: ArrayLike) -> None:
        """Apply one motor current per joint [A] (each saturated at its limit) over one
        sample, with the coupling forces; n += 1. ValueError (nothing stepped) for a
        wrong number of currents or a non-finite one.
        """
        if type(currents_a) is list:          # the node's effort list: no array round trip
            currents = [float(i) for i in currents_a]
        else:
            currents = np.asarray(currents_a, dtype=np.float64).ravel().tolist()
        if len(currents) != self.n_joints:
            raise ValueError(f'{len(currents)} motor current(s) for {self.n_joints} joint(s) '
                             f'{list(self.joint_names)}')
        for name, i in zip(self.joint_names, currents):
            if not math.isfinite(i):
                raise ValueError(f'motor current of joint {name!r} must be finite, got {i!r}')
        single = self._single
        if single is not None:
            single.step(currents[0])
            return
        rows = self._rows
        if rows is None:
            for j, i in zip(self.joints, currents):
                j.step(i)
            return
        forces = []
        for i, lim, km in zip(currents, self._limits, self._kms):
            forces.append(km * (lim if i > lim else -lim if i < -lim else i))
        for j, i, row in zip(self.joints, currents, rows):
            ext = 0.0
            for k, c in row:
                ext += c * forces[k]
            j.step(i, ext)
