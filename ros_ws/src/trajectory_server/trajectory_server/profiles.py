"""Reference profiles for the slider (pure numpy, no rclpy).

A reference holds position r [m], velocity dr/dt [m/s] and acceleration
d²r/dt² [m/s²] at the samples t_n = n*dt, n = 0 .. N-1, of one trial. Positions
are along the rail, positive away from the home end.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .csv_reference import read_csv_samples

__all__ = ['Reference', 'printer_profile', 'sinusoid_profile', 'csv_profile', 'make_reference',
           'PROFILES', 'fade_in', 'start_from_rest_problems', 'START_TOLERANCES',
           'DEFAULT_FADE_IN_S', 'delayed']

#: Default fade-in of the profiles that do not start at rest by themselves [s].
DEFAULT_FADE_IN_S = 0.5

#: Tolerances of :func:`start_from_rest_problems`: position [m], velocity [m/s],
#: acceleration [m/s²] at t = 0.
START_TOLERANCES = (1e-6, 1e-6, 1e-3)


def _positive(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')
    return value


def _finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(value):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return value


def _samples(name: str, duration: float, dt: float) -> int:
    """duration/dt as an integer, ValueError if it is not (nearly) one."""
    k = round(duration / dt)
    if abs(k * dt - duration) > 1e-9 * max(duration, dt):
        raise ValueError(f'{name} = {duration!r} s is not a whole number of samples '
                         f'of dt = {dt!r} s')
    return int(k)


@dataclass(frozen=True)
class Reference:
    """Reference of one trial: N samples at sample time ``dt`` [s].

    Attributes
    ----------
    dt : sample time [s].
    position, velocity, acceleration : arrays of N floats [m], [m/s], [m/s²]
        (stored as read-only float64 copies).
    """

    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        for name in ('position', 'velocity', 'acceleration'):
            arr = np.array(getattr(self, name), dtype=float)  # copy
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, 'dt', float(self.dt))
        self.validate()

    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.position.shape[0])

    @property
    def t(self) -> np.ndarray:
        """Sample times n*dt [s], n = 0 .. N-1."""
        return np.arange(self.n) * self.dt

    @property
    def duration_s(self) -> float:
        """N*dt [s]."""
        return self.n * self.dt

    def validate(self) -> 'Reference':
        """Raise ValueError unless dt > 0 and the three arrays are 1-D, finite, of
        equal length N >= 1.
        """
        _positive('Reference.dt', self.dt)
        n = None
        for name in ('position', 'velocity', 'acceleration'):
            arr = getattr(self, name)
            if arr.ndim != 1:
                raise ValueError(f'Reference.{name} must be 1-D, got shape {arr.shape}')
            if n is None:
                n = arr.shape[0]
                if n < 1:
                    raise ValueError('Reference.position must have at least one sample')
            elif arr.shape[0] != n:
                raise ValueError(f'Reference.{name} has {arr.shape[0]} samples, position has {n}')
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f'Reference.{name} is not finite at sample {int(bad[0])}')
        return self


def _quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives
    with respect to τ (exact 0 / 1 at τ = 0, 1).
    """
    s = tau ** 3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = tau ** 2 * (30.0 + tau * (-60.0 + 30.0 * tau))
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau))
    return s, ds, dds


def fade_in(ref: Reference, fade_s: float) -> Reference:
    """The reference started smoothly from rest at its own start position r(0).

    r_f(t) = r(0) + w(t)·(r(t) − r(0)) with the minimum-jerk window
    w(t) = s(t/T), s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ for t < T = ``fade_s`` and w = 1 after;
    exact derivatives ṙ_f = w'·(r − r(0)) + w·ṙ, r̈_f = w''·(r − r(0)) + 2w'·ṙ + w·r̈.
    Since w(0) = w'(0) = w''(0) = 0 and w(T) = 1, w'(T) = w''(T) = 0, the result
    starts at r(0) with ṙ_f(0) = r̈_f(0) = 0 and joins r with continuous position,
    velocity and acceleration (C2) at T; from T on it equals r bit for bit.
    ``fade_s`` = 0 returns ``ref`` unchanged.

    Parameters
    ----------
    ref : the reference.
    fade_s : fade-in length T [s], 0 <= T <= the reference's duration.
    """
    fade_s = _finite('fade_in_s', fade_s)
    if fade_s < 0.0:
        raise ValueError(f'fade_in_s must be >= 0, got {fade_s!r}')
    if fade_s > ref.duration_s:
        raise ValueError(f'fade_in_s = {fade_s!r} s is longer than the reference '
                         f'({ref.duration_s!r} s)')
    if fade_s == 0.0:
        return ref
    t = ref.t
    m = int(np.count_nonzero(t < fade_s))  # samples inside the window
    w, dw, ddw = _quintic(t[:m] / fade_s)
    dw = dw / fade_s
    ddw = ddw / fade_s ** 2
    r0 = ref.position[0]
    d = ref.position[:m] - r0
    pos = ref.position.copy()
    vel = ref.velocity.copy()
    acc = ref.acceleration.copy()
    pos[:m] = r0 + w * d
    vel[:m] = dw * d + w * ref.velocity[:m]
    acc[:m] = ddw * d + 2.0 * dw * ref.velocity[:m] + w * ref.acceleration[:m]
    return Reference(ref.dt, pos, vel, acc)


def delayed(ref: Reference, delay_s: float) -> Reference:
    """The reference held at rest at its start position r(0) for ``delay_s`` [s]
    (a whole number d of samples), then ``ref``: N + d samples, r_d[n] = r(0) and
    ṙ_d = r̈_d = 0 for n < d, r_d[n] = r[n − d] after (bit for bit). ``ref`` must start
    at rest (:func:`start_from_rest_problems`), else the join would jump in velocity
    or acceleration: ValueError. ``delay_s`` = 0 returns ``ref`` unchanged.

    Several joints on one time grid (trajectory_server's ``start_delay_s``): a joint
    that starts later builds its profile over the duration less the delay.
    """
    delay_s = _finite('start_delay_s', delay_s)
    if delay_s < 0.0:
        raise ValueError(f'start_delay_s must be >= 0, got {delay_s!r}')
    d = _samples('start_delay_s', delay_s, ref.dt)
    if d == 0:
        return ref
    problems = start_from_rest_problems(float(ref.position[0]), float(ref.velocity[0]),
                                        float(ref.acceleration[0]))
    if problems:
        raise ValueError(f'start_delay_s = {delay_s!r} s needs a profile that starts at rest: '
                         + '; '.join(problems))
    return Reference(ref.dt, np.concatenate([np.full(d, ref.position[0]), ref.position]),
                     np.concatenate([np.zeros(d), ref.velocity]),
                     np.concatenate([np.zeros(d), ref.acceleration]))


def start_from_rest_problems(position_m: float, velocity_mps: float, acceleration_mps2: float,
                             initial_position_m: float | None = None,
                             tolerances: tuple[float, float, float] = START_TOLERANCES
                             ) -> list[str]:
    """Why a reference starting at (r(0) [m], ṙ(0) [m/s], r̈(0) [m/s²]) cannot be
    tracked from the plant's initial state (at rest at ``initial_position_m`` [m];
    None = position not checked): one sentence per value beyond its tolerance, []
    if it starts at rest there. The plant starts every trial at rest, so such a
    start error is not learnable by ILC (the first sample's error cannot be changed
    at all, the next ones only with very large currents).
    """
    tol_p, tol_v, tol_a = tolerances
    problems = []
    if initial_position_m is not None and abs(position_m - initial_position_m) > tol_p:
        problems.append(f"r(0) = {position_m:.6g} m differs from the plant's initial position "
                        f'{initial_position_m:.6g} m')
    if abs(velocity_mps) > tol_v:
        problems.append(f'ṙ(0) = {velocity_mps:.6g} m/s is not 0 (the plant starts at rest)')
    if abs(acceleration_mps2) > tol_a:
        problems.append(f'r̈(0) = {acceleration_mps2:.6g} m/s² is not 0 (the plant starts '
                        'at rest)')
    return problems


def printer_profile(dt: float = 1e-3, duration_s: float = 10.0, stroke_m: float = 0.1,
                    move_time_s: float = 0.2, dwell_s: float = 0.5,
                    start_m: float = 0.0) -> Reference:
    """Printer-like back-and-forth motion: dwell, move out, dwell, move back, ...

    The trial starts at rest at ``start_m`` with a dwell of ``dwell_s``; each move is
    a quintic (minimum-jerk) blend over ``move_time_s`` from one end to the other
    (``start_m`` ↔ ``start_m + stroke_m``), followed by a dwell of ``dwell_s``. Moves
    that would not end by ``duration_s`` are not started: the profile ends at rest.
    It starts at rest by construction, so it needs no :func:`fade_in`. The peak speed is
    1.875·|stroke|/move_time, the peak acceleration
    5.7735·|stroke|/move_time².

    Parameters
    ----------
    dt : sample time [s]; move_time_s and dwell_s must be whole numbers of samples.
    duration_s : trial length [s] (N = duration/dt samples).
    stroke_m : signed move length [m] (positive: first move along +x).
    move_time_s : duration of one move [s].
    dwell_s : rest before the first move and after every move [s].
    start_m : home position [m].
    """
    dt = _positive('dt', dt)
    duration_s = _positive('duration_s', duration_s)
    stroke_m = _finite('stroke_m', stroke_m)
    move_time_s = _positive('move_time_s', move_time_s)
    dwell_s = _finite('dwell_s', dwell_s)
    if dwell_s < 0.0:
        raise ValueError(f'dwell_s must be >= 0, got {dwell_s!r}')
    start_m = _finite('start_m', start_m)
    n = _samples('duration_s', duration_s, dt)
    m = _samples('move_time_s', move_time_s, dt)
    w = _samples('dwell_s', dwell_s, dt)
    if n < 1 or m < 1:
        raise ValueError('duration_s and move_time_s must be at least one sample')
    pos = np.full(n, start_m)
    vel = np.zeros(n)
    acc = np.zeros(n)
    j = np.arange(m + 1)
    s, ds, dds = _quintic(j / m)  # τ = j/m exactly rational: s[0] = 0, s[m] = 1
    direction = 1.0
    here = start_m
    k0 = w  # first sample of the move; the move ends (τ = 1) at sample k0 + m
    while k0 + m <= n - 1:
        seg = slice(k0, k0 + m + 1)
        pos[seg] = here + direction * stroke_m * s
        vel[seg] = direction * stroke_m / move_time_s * ds
        acc[seg] = direction * stroke_m / move_time_s ** 2 * dds
        here = here + direction * stroke_m
        pos[k0 + m + 1:] = here
        direction = -direction
        k0 += m + w
    return Reference(dt, pos, vel, acc)


def sinusoid_profile(dt: float, duration_s: float, amplitude_m: float, frequency_hz: float,
                     offset_m: float = 0.0, fade_in_s: float = DEFAULT_FADE_IN_S) -> Reference:
    """r(t) = offset + A·sin(2π f t) [m] with its exact derivatives, faded in from
    rest at ``offset_m`` over the first ``fade_in_s`` [s] (:func:`fade_in`).

    Without the fade-in (``fade_in_s`` = 0) the velocity at t = 0 is 2π f A while the
    plant starts at rest: an initial error that no learning removes.
    """
    dt = _positive('dt', dt)
    duration_s = _positive('duration_s', duration_s)
    amplitude_m = _finite('amplitude_m', amplitude_m)
    frequency_hz = _finite('frequency_hz', frequency_hz)
    if frequency_hz < 0.0:
        raise ValueError(f'frequency_hz must be >= 0, got {frequency_hz!r}')
    offset_m = _finite('offset_m', offset_m)
    n = _samples('duration_s', duration_s, dt)
    t = np.arange(n) * dt
    w = 2.0 * math.pi * frequency_hz
    return fade_in(Reference(dt, offset_m + amplitude_m * np.sin(w * t),
                             amplitude_m * w * np.cos(w * t),
                             -amplitude_m * w * w * np.sin(w * t)), fade_in_s)


def csv_profile(path: str | os.PathLike[str], dt: float | None = None) -> Reference:
    """Reference from a CSV file with a header row and columns
    ``t,position[,velocity[,acceleration]]`` (s, m, m/s, m/s²).

    Time must start at 0 and be uniformly spaced (relative tolerance 1e-6); if
    ``dt`` is given it must match the spacing. Missing velocity / acceleration
    columns are derived with second-order finite differences (``np.gradient``).
    Blank lines and lines starting with ``#`` are skipped. Errors are ValueError
    naming the file and line (row) number.
    """
    path = os.fspath(path)
    if dt is not None:
        dt = _positive('dt', dt)
    return Reference(*read_csv_samples(path, dt))


PROFILES: dict[str, Callable[..., Reference]] = {
    'printer': printer_profile,
    'sinusoid': sinusoid_profile,
    'csv': csv_profile,
}


def make_reference(profile: str, **kwargs: Any) -> Reference:
    """Build a reference by name: 'printer', 'sinusoid' or 'csv' (kwargs go to
    the profile function).
    """
    try:
        fn = PROFILES[profile]
    except KeyError:
        raise ValueError(f'unknown profile {profile!r}; choose one of {sorted(PROFILES)}') from None
    try:
        return fn(**kwargs)
    except TypeError as exc:
        raise ValueError(f'profile {profile!r}: {exc}') from None
