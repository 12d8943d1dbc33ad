"""Disturbance forces on the slider [N]: the repeating step and the ones that vary
from trial to trial (pure numpy / scipy, no rclpy). Positive along +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ['Disturbance', 'VaryingDisturbance', 'ForceSource', 'seed_key']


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

    def check(self, dt: float, nominal: ForceSource | None) -> None:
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

    def step_for_trial(self, nominal: ForceSource | None, trial: int,
                       joint: int = 0) -> ForceSource | None:
        """The step of trial ``trial`` (the nominal one if the step does not vary);
        ``joint`` > 0 (joint index in a :class:`MultiAxisSimulation`) draws from
        (seed, trial, 1, joint) instead of (seed, trial, 1).
        """
        if not self.random_step:
            return nominal
        base = nominal if isinstance(nominal, Disturbance) else Disturbance(0.0, 0.0)
        rng = np.random.default_rng(seed_key(self.seed, trial, 1, joint))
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
        self._rng = np.random.default_rng(seed_key(spec.seed, trial, 2, joint))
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


def seed_key(seed: int, trial: int, *stream: int) -> list[int]:
    """RNG seed sequence [seed, trial, *stream], the last stream entry (the joint
    index) left out when it is 0, so joint 0 draws exactly what one joint drew before
    several joints existed.
    """
    key = [int(seed), int(trial), *(int(s) for s in stream)]
    if stream and key[-1] == 0:
        key.pop()
    return key


class ForceSource(Protocol):  # anything with force_at(t) can be a disturbance
    def force_at(self, t: float) -> float: ...
