"""One trial of the lockstep loop, sample by sample (pure Python / numpy, no rclpy).

The ``Pid`` half of the control_toolbox ``Pid`` / ``PidROS`` split: ``pd_controller``
(:mod:`ilc_controller.pd_controller_node`) only converts messages to and from a
:class:`TrialController`, and the numpy closed loop (:mod:`ilc_controller.closed_loop`)
drives the same object against ``slider_sim.plant.SliderSimulation``, so both apply
the same command to the same state by construction.

Per trial:

1. :meth:`TrialController.arm` with trial k, the reference (r [m], ṙ [m/s], r̈ [m/s²],
   dt [s]), the feed-forward Δu_k [A] and the phase of trial k (:class:`Phase`);
2. :meth:`TrialController.receive` for every state that arrives (stamp [ns], position
   [m], velocity [m/s]): it classifies the state (the expected one, a duplicate, a
   stale, a lost gap, a bad one; rules in :mod:`ilc_motion_common.lockstep`) and
   returns the command current u [A] to send, or None (not answered). Faults are
   counted in :attr:`TrialController.counters` and queued in
   :attr:`TrialController.faults` (log text and severity) for the caller to log;
3. after sample N−1 (``active`` False): :meth:`TrialController.record`, the trial's
   signals and health.

The command of sample n (:meth:`TrialController.answer`): e = r − y, ė = ṙ − v,
u_fb = Kp·e + Kd·ė (:class:`ilc_controller.pd.PDController`) and

- PD and ILC trials: u = u_fb + Δu_k[n] (in PD trials Δu_0 = 0 from the learner);
- LFFC trials: u = u_fb + u_lffc[n], Δu_k is not applied; u_lffc = MRAS learning
  feed-forward (:class:`ilc_controller.lffc.MRASFeedforward`), whose parameters
  then adapt with u_fb and carry over from one LFFC trial to the next.

A feed-forward whose magnitude exceeds the current limit is refused
(:meth:`TrialController.check_feedforward`), never clipped: the drive (slider_sim)
saturates the current, a feed-forward it cannot apply is a fault.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum
from typing import Any, Protocol, Sequence

import numpy as np

from ilc_motion_common.array_codec import PHASE_ILC, PHASE_LFFC, PHASE_PD
from ilc_motion_common.lockstep import LockstepCounters

from .lffc import PARAMETER_NAMES, MRASFeedforward

__all__ = ['Phase', 'LFFC_SIGNALS', 'CommandLaw', 'StateFault', 'TrialRecord',
           'TrialController']

#: The extra signals of an LFFC trial, after TRIAL_SIGNALS: u_lffc [A] and the
#: parameters a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A] used at each sample.
LFFC_SIGNALS: tuple[str, ...] = ('u_lffc',) + tuple(f'lffc_{p}' for p in PARAMETER_NAMES)

#: Different bad-state faults logged at once per trial; repeats and more are throttled.
_FAULTS_LOGGED_AT_ONCE = 10


class Phase(IntEnum):
    """What a trial applies besides the PD: PD (Δu_0, zero), LFFC (u_lffc, not Δu_k)
    or ILC (the learned Δu_k). The values are ``ilc_interfaces/TrialData``'s PHASE_*
    (:mod:`ilc_motion_common.array_codec`); the experiment plan decides each trial's
    phase and ``trial/start`` carries it.
    """

    PD = PHASE_PD
    LFFC = PHASE_LFFC
    ILC = PHASE_ILC


class CommandLaw(Protocol):
    """A feedback law: ``command(e [m], ė [m/s]) -> u_fb [A]`` (e.g. PDController)."""

    def command(self, e_m: float, e_dot_mps: float) -> float: ...


@dataclass(frozen=True)
class StateFault:
    """A state that was not the expected one, for the log.

    ``kind``: 'bad' (also a conflicting duplicate: 'conflict'), 'duplicate', 'stale'
    or 'lost'; ``text``: the log line; ``throttle``: a repeat of a flood (log it
    throttled). Duplicates and stale states are warnings, the others errors.
    """

    kind: str
    text: str
    throttle: bool = False


@dataclass(frozen=True)
class TrialRecord:
    """One finished (or abandoned) trial.

    ``signals``: ``ilc_motion_common.array_codec.TRIAL_SIGNALS`` t [s], r [m], y [m],
    v [m/s], e = r − y [m], u_fb [A], u_ff [A] (the feed-forward applied: Δu_k, or
    u_lffc in an LFFC trial), u [A] (the command sent, before the drive's saturation),
    then LFFC_SIGNALS in an LFFC trial; N values each, NaN at lost samples.
    ``health``: the lockstep counters.
    """

    trial: int
    phase: Phase
    dt: float
    signals: dict[str, np.ndarray]
    health: LockstepCounters

    @property
    def valid(self) -> bool:
        """The trial may be learned from (nothing lost, no conflicting duplicate)."""
        return self.health.valid


class TrialController:
    """PD feedback plus the trial's feed-forward, answering one state at a time.

    Parameters
    ----------
    pd : the PD law (``command(e_m, e_dot_mps) -> A``), e.g. ``PDController``.
    lffc : the MRAS learning feed-forward of the LFFC trials (None: no LFFC trial
        can be armed). It is never reset here: its parameters carry over.
    current_limit_a : refuse a feed-forward with |Δu| above this [A] (> 0; inf = none).

    Read-only attributes for the caller: ``trial``, ``phase``, ``active`` (armed and
    not finished), ``next_sample`` (the index of the state expected next),
    ``n_samples``, ``dt`` [s], ``dt_ns``, ``lffc_on``, ``counters``, ``faults``.
    """

    def __init__(self, pd: CommandLaw, lffc: MRASFeedforward | None = None,
                 current_limit_a: float = math.inf) -> None:
        limit = float(current_limit_a)
        if math.isnan(limit) or limit <= 0.0:
            raise ValueError(f'current_limit_a must be > 0 (inf = none), got {current_limit_a!r}')
        self.pd = pd
        self._command = pd.command
        self.lffc = lffc
        self.current_limit_a = limit
        self.trial = -1
        self.phase: Phase | None = None
        self.active = False
        self.next_sample = 0
        self.n_samples = 0
        self.dt = 0.0
        self.dt_ns = 0
        self.lffc_on = False
        self.counters = LockstepCounters()        # this trial's unexpected states
        #: Faults of the last ``receive`` calls, oldest first; the caller logs and clears.
        self.faults: list[StateFault] = []
        self._faults_logged: set[str] = set()
        # The armed trial (python lists: the cheapest per-sample indexing).
        self._r = self._ff = np.empty(0)
        self._r_l: list[float] = []
        self._rd_l: list[float] = []
        self._ff_l: list[float] = []
        self._y = self._v = self._u_fb = self._u = self._u_lffc = np.empty(0)
        self._lffc_rd: list[float] = []           # LFFC regressor inputs ṙ, r̈ per sample
        self._lffc_rdd: list[float] = []
        self._lffc_theta: list[tuple[float, ...]] = []  # normalised θ used at sample n

    # ------------------------------------------------------ once per trial
    def check_feedforward(self, values: np.ndarray, n_samples: int | None = None) -> float:
        """Return max |Δu| [A] of a feed-forward the controller can apply.

        ValueError naming what is wrong otherwise (length, non-finite values, above
        the current limit).
        """
        if n_samples is not None and values.size != n_samples:
            raise ValueError(f'{values.size} values, the reference has {n_samples}')
        if not np.all(np.isfinite(values)):
            raise ValueError('non-finite values')
        peak = float(np.max(np.abs(values), initial=0.0))
        if peak > self.current_limit_a:
            raise ValueError(f'max |Δu| {peak:.3e} A exceeds the current limit '
                             f'{self.current_limit_a:g} A (current_limit_a)')
        return peak

    def arm(self, trial: int, reference: Any, delta_u: np.ndarray | None, phase: Phase) -> None:
        """Start trial ``trial`` at sample 0 (abandons an active one).

        ``reference``: dt [s], position r [m], velocity ṙ [m/s] and, for an LFFC trial,
        acceleration r̈ [m/s²] (N values each; ``dt_ns`` is used if it has one);
        ``delta_u``: Δu_k [A], N values (None = zeros; checked, not applied in an LFFC
        trial); ``phase``: PD, LFFC or ILC. ValueError for a feed-forward that does
        not fit, or an LFFC trial without an LFFC. The arrays are copied.
        """
        phase = Phase(phase)
        r = np.array(reference.position, dtype=np.float64).ravel()
        rd = np.array(reference.velocity, dtype=np.float64).ravel()
        n = r.size
        if rd.size != n or n == 0:
            raise ValueError(f'reference: {n} positions and {rd.size} velocities, expected '
                             'N > 0 of each')
        dt = float(reference.dt)
        dt_ns = int(getattr(reference, 'dt_ns', round(dt * 1e9)))
        if not (math.isfinite(dt) and dt > 0.0 and dt_ns > 0):
            raise ValueError(f'reference dt must be > 0, got {reference.dt!r}')
        if delta_u is None:
            ff = np.zeros(n)
        else:
            ff = np.array(delta_u, dtype=np.float64)
            if ff.shape != (n,):
                raise ValueError(f'delta_u must have {n} values, got shape {ff.shape}')
            self.check_feedforward(ff, n)
        lffc_on = phase is Phase.LFFC
        if lffc_on:
            if self.lffc is None:
                raise ValueError(f'trial {trial} is an LFFC trial but the controller has no '
                                 'LFFC')
            rdd = np.array(reference.acceleration, dtype=np.float64).ravel()
            rd_ff, rdd_ff = self.lffc.reference_inputs(r, rd, rdd, dt)
            self._lffc_rd, self._lffc_rdd = rd_ff.tolist(), rdd_ff.tolist()
            self._u_lffc = np.zeros(n)
            self._lffc_theta = [(0.0, 0.0, 0.0, 0.0)] * n
        self.trial, self.phase, self.lffc_on = int(trial), phase, lffc_on
        self.n_samples, self.dt, self.dt_ns = n, dt, dt_ns
        self._r, self._r_l, self._rd_l = r, r.tolist(), rd.tolist()
        self._ff, self._ff_l = ff, ff.tolist()
        self._y, self._v, self._u_fb, self._u = (np.zeros(n) for _ in range(4))
        self.counters.reset()
        self.faults.clear()
        self._faults_logged.clear()
        self.next_sample = 0
        self.active = True

    def abandon(self) -> None:
        """Stop the active trial (no more states are answered until the next ``arm``)."""
        self.active = False

    def record(self) -> TrialRecord:
        """The armed trial's signals (see :class:`TrialRecord`) and a copy of its counters."""
        if self.phase is None:
            raise ValueError('no trial was armed')
        n = self.n_samples
        signals = {
            't': np.arange(n) * self.dt,
            'r': self._r,
            'y': self._y,
            'v': self._v,
            'e': self._r - self._y,
            'u_fb': self._u_fb,
            'u_ff': self._ff,
            'u': self._u,
        }
        if self.lffc_on and self.lffc is not None:
            signals['u_ff'] = self._u_lffc
            signals['u_lffc'] = self._u_lffc
            # θ (normalised) -> physical units exactly as MRASFeedforward.parameters does.
            s = self.lffc.settings
            theta = np.array(self._lffc_theta, dtype=np.float64).reshape(n, 4)
            signals['lffc_a_m'] = theta[:, 0] * (1.0 / float(s.acceleration_scale_mps2))
            signals['lffc_b_m'] = theta[:, 1] * (1.0 / float(s.velocity_scale_mps))
            signals['lffc_c_m'] = theta[:, 2].copy()
            signals['lffc_d_m'] = theta[:, 3].copy()
        return TrialRecord(self.trial, self.phase, self.dt, signals, replace(self.counters))

    # ------------------------------------------------------------ hot path
    def receive(self, stamp_ns: int, position: Sequence[float],
                velocity: Sequence[float]) -> float | None:
        """Classify a state of the active trial and answer it: the command u [A] to send
        for it (also a duplicate's repeated command), or None (not answered).

        ``stamp_ns``: the state's stamp, n·dt [ns] from the trial's start; ``position``
        [m], ``velocity`` [m/s]: one value each. Faults are counted and queued in
        ``faults``. Call only while ``active``.
        """
        n = self.next_sample
        if stamp_ns != n * self.dt_ns:
            return self._unexpected(stamp_ns, position, velocity)
        try:
            y = position[0]
            v = velocity[0]
        except IndexError:
            self._bad(n, f'{len(position)} position / {len(velocity)} velocity values, '
                         'expected 1 each')
            return None
        if self.lffc_on:
            return self._answer_lffc(n, y, v)
        u_fb = self._command(self._r_l[n] - y, self._rd_l[n] - v)
        u = u_fb + self._ff_l[n]
        if u - u != 0.0:  # NaN or ±inf: y or v not finite (Δu was checked finite)
            self._bad(n, f'non-finite position {y!r} m / velocity {v!r} m/s')
            return None
        self._y[n] = y
        self._v[n] = v
        self._u_fb[n] = u_fb
        self._u[n] = u
        m = n + 1
        self.next_sample = m
        if m == self.n_samples:
            self.active = False
        return u

    def answer(self, n: int, y: float, v: float) -> float | None:
        """The command u [A] for state n = ``next_sample`` with position y [m] and
        velocity v [m/s] (None: not finite, a bad state); ``receive`` without the stamp.
        """
        if n != self.next_sample or not self.active:
            raise ValueError(f'sample {n} is not the expected one ({self.next_sample}, '
                             f'active {self.active})')
        return self.receive(n * self.dt_ns, (y,), (v,))

    def _answer_lffc(self, n: int, y: float, v: float) -> float | None:
        """An LFFC trial's state n: u = u_fb + u_lffc, then θ adapts with u_fb. Kept
        separate so the PD / ILC path pays one bool test for the LFFC mode.
        """
        u_fb = self._command(self._r_l[n] - y, self._rd_l[n] - v)
        lffc = self.lffc
        assert lffc is not None  # arm() refuses an LFFC trial without one
        u_ff = lffc.feedforward(self._lffc_rd[n], self._lffc_rdd[n])
        u = u_fb + u_ff
        if u - u != 0.0:  # NaN or ±inf: y or v not finite, or the LFFC blew up
            self._bad(n, f'non-finite position {y!r} m / velocity {v!r} m/s or LFFC '
                         f'feed-forward {u_ff!r} A')
            return None
        self._y[n] = y
        self._v[n] = v
        self._u_fb[n] = u_fb
        self._u[n] = u
        self._u_lffc[n] = u_ff
        self._lffc_theta[n] = lffc.normalized_parameters   # the θ u_ff used
        lffc.adapt(u_fb, self.dt)
        m = n + 1
        self.next_sample = m
        if m == self.n_samples:
            self.active = False
        return u

    # ------------------------------------------------ cold path: faults
    def _bad(self, n: int, what: str) -> None:
        c = self.counters
        c.bad += 1
        text = (f'trial {self.trial} sample {n}: bad state ({what}): not answered, not '
                f'stored ({c.bad} bad states this trial); waiting for a good state {n}')
        # Each different fault is logged at once (the first few per trial), repeats of a
        # flood are throttled; the count in the trial data label is always exact.
        logged = self._faults_logged
        first = what not in logged and len(logged) < _FAULTS_LOGGED_AT_ONCE
        if first:
            logged.add(what)
        self.faults.append(StateFault('bad', text, throttle=not first))
        return None

    def _unexpected(self, stamp_ns: int, position: Sequence[float],
                    velocity: Sequence[float]) -> float | None:
        n = self.next_sample
        c = self.counters
        m, off_grid = divmod(stamp_ns, self.dt_ns)
        if off_grid:
            self._bad(n, f'stamp {stamp_ns / 1e9:.9f} s is not a multiple of dt')
            return None
        if n > 0 and m == n - 1:
            # A repeat of the state we answered (the plant resends state 0 while our
            # command may have been lost in discovery): answer it again, identically.
            same = (len(position) == 1 and len(velocity) == 1
                    and position[0] == self._y[n - 1] and velocity[0] == self._v[n - 1])
            if not same:
                c.bad += 1
                c.conflicts += 1
                self.faults.append(StateFault('conflict', (
                    f'trial {self.trial}: a second state {n - 1} with different values '
                    f'(position {list(position)} vs {self._y[n - 1]!r} m): is a second '
                    'plant publishing? Not answered; the trial is marked invalid')))
                return None
            c.dup += 1
            if n > 1:  # a resend of state 0 is part of the start-up handshake
                self.faults.append(StateFault('duplicate', (
                    f'trial {self.trial}: duplicate state {n - 1} answered again with the '
                    f'same command ({c.dup} duplicates this trial)'), throttle=True))
            return float(self._u[n - 1])
        if m < n or m >= self.n_samples:
            c.stale += 1
            self.faults.append(StateFault('stale', (
                f'trial {self.trial}: stale state {m} ({stamp_ns / 1e9:.6f} s) ignored, '
                f'expected state {n}; {c.stale} stale this trial'), throttle=True))
            return None
        # m > n: states n .. m−1 never arrived. Never integrate over the gap: mark the
        # lost samples NaN, the trial invalid, and answer state m so the loop goes on.
        lost = m - n
        c.lost += lost
        for buf in (self._y, self._v, self._u_fb, self._u):
            buf[n:m] = np.nan
        if self.lffc_on:
            self._u_lffc[n:m] = np.nan
            self._lffc_theta[n:m] = [(math.nan,) * 4] * lost
        self.faults.append(StateFault('lost', (
            f'trial {self.trial}: state {m} arrived while expecting {n}: {lost} state(s) '
            f'lost ({c.lost} this trial); samples {n}..{m - 1} are NaN and the trial will be '
            'published with valid=0 (not learned)')))
        self.next_sample = m
        return self.receive(stamp_ns, position, velocity)
