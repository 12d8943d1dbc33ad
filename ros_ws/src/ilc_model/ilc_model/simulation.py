"""Per-sample lockstep simulator of one slider axis (pure numpy, no rclpy).

``SliderSimulation`` integrates a ``slider.LinearFrictionPlant`` sample by sample with the
held motor current, the disturbances of ``disturbance``, measurement noise and the
current limit: the plant of slider_sim's node and of the numpy closed loop
(``ilc_controller.closed_loop``).
"""

from __future__ import annotations

import math

import numpy as np

from .disturbance import Disturbance, ForceSource, VaryingDisturbance
from .slider import LinearFrictionPlant

__all__ = ['SliderSimulation']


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
                 disturbance: ForceSource | None = None, noise_std_m: float = 0.0,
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

    def trial_disturbance(self) -> ForceSource | None:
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
        if self._rigid:
            self._step_rigid(i, external_force_n)
        else:
            self._step_flexible(i, external_force_n)
        self.last_current_a = i
        self.last_force_n = self._km * i
        self.n += 1
        self._noise_now = self._next_noise()

    # ------------------------------------------------------------ internals
    def _held_force(self, external_force_n: float) -> float:
        """The force held over this sample [N]: the band-limited force (when on) plus
        ``external_force_n`` (called when one of them is on).
        """
        band = self._band
        if band is None:
            return float(external_force_n)
        if external_force_n:
            return band.at(self.n) + float(external_force_n)
        return band.at(self.n)

    def _step_rigid(self, i: float, external_force_n: float) -> None:
        """One sample of the rigid plant (plain floats), current ``i`` [A] saturated."""
        dist = self._dist_k
        t0 = self.n * self.dt
        h = self._h
        dc, slope = self._dc, self._slope
        tanh = math.tanh
        v, x = self._v, self._x
        p00, p01, p10, p11 = self._p00, self._p01, self._p10, self._p11
        gc0, gc1, gd0, gd1 = self._gc0, self._gc1, self._gd0, self._gd1
        ui0, ui1 = self._gi0 * i, self._gi1 * i
        if self._band is not None or external_force_n:  # forces held over the sample
            fb = self._held_force(external_force_n)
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

    def _step_flexible(self, i: float, external_force_n: float) -> None:
        """One sample of a plant of any order, current ``i`` [A] saturated.

        Same arithmetic as the per-substep recursion
          x[j+1] = phi x[j] + gamma_i i + gamma_c F_c[j] + gamma_d F_d[j],
        but with the free response and the impulse responses precomputed: per sample
        two matrix-vector products plus a scalar loop over the substeps for the
        (sequential) Coulomb force.
        """
        x0 = self._state
        vrel = (self._mv @ x0 + self._wi * i).tolist()
        fds = self._disturbance_forces(external_force_n)
        if fds is not None:
            self._add_response(vrel, self._hd, fds)
        s = self._phi_s @ x0 + self._gi_s * i
        dc = self._dc
        if dc:  # the Coulomb force of each substep, its response added before the next
            slope, tanh, hc = self._slope, math.tanh, self._hc
            nsub = self.substeps
            fcs = [0.0] * nsub
            for m in range(nsub):
                f = -dc * tanh(slope * vrel[m])
                fcs[m] = f
                for j in range(m + 1, nsub):
                    vrel[j] += hc[j - 1 - m] * f
            s += self._cc @ fcs
        if fds is not None:
            s += self._cd @ fds
        self._state = s
        self._y, self._vr = (self._out @ s).tolist()

    def _disturbance_forces(self, external_force_n: float) -> list[float] | None:
        """Disturbance force [N] of each substep of this sample (the step disturbance
        plus the held forces); None when every one is 0.
        """
        dist = self._dist_k
        held = self._band is not None or external_force_n
        if dist is None and not held:
            return None
        fb = self._held_force(external_force_n) if held else 0.0
        t0, h = self.n * self.dt, self._h
        fds = [0.0] * self.substeps
        any_fd = False
        for j in range(self.substeps):
            f = fb if dist is None else dist.force_at(t0 + j * h)
            if held and dist is not None:
                f += fb
            if f:
                fds[j] = f
                any_fd = True
        return fds if any_fd else None

    def _add_response(self, vrel: list[float], impulse: list[float],
                      forces: list[float]) -> None:
        """Add to ``vrel`` (velocity per substep) the response to ``forces`` (one per
        substep) through ``impulse`` (the velocity's impulse response).
        """
        nsub = self.substeps
        for m in range(nsub):
            f = forces[m]
            if f:
                for j in range(m + 1, nsub):
                    vrel[j] += impulse[j - 1 - m] * f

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
