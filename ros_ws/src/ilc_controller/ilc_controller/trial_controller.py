"""One trial of the lockstep loop, sample by sample (pure Python / numpy, no rclpy).

The ``Pid`` half of the control_toolbox ``Pid`` / ``PidROS`` split: ``pd_controller``
(:mod:`ilc_controller.pd_controller_node`) only converts messages to and from a
:class:`TrialController`, and the numpy closed loop (:mod:`ilc_controller.closed_loop`)
drives the same object against ``ilc_model.simulation.SliderSimulation``, so both apply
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

Several joints (docs/ARCHITECTURE.md, "Several joints"): one PD law (and, for LFFC
trials, one LFFC) per joint, decoupled; the reference, Δu_k and the recorded signals
are (n_joints, N) arrays (row j = joint j; ``t`` is (N,)); a state carries n_joints
positions and velocities and is answered with n_joints currents. One joint runs its
own scalar code (:meth:`TrialController.receive_one`), as fast as before.

The command of sample n (:meth:`TrialController.answer`): e = r − y, ė = ṙ − v,
u_fb = Kp·e + Kd·ė (:class:`ilc_controller.pd.PDController`) and

- PD and ILC trials: u = u_fb + Δu_k[n] (in PD trials Δu_0 = 0 from the learner);
- LFFC trials: u = u_fb + u_lffc[n], Δu_k is not applied; u_lffc = MRAS learning
  feed-forward (:class:`ilc_controller.lffc.MRASFeedforward`), whose parameters
  then adapt with u_fb and carry over from one LFFC trial to the next. Arming an LFFC
  trial k keeps its start parameters; arming k again (a rerun of an aborted or
  refused attempt) restores them, so the rerun repeats trial k exactly.

A feed-forward whose magnitude exceeds the current limit is refused, never clipped
(:meth:`TrialController.check_feedforward`, :mod:`ilc_controller.trial_inputs`). The
types of a trial are in :mod:`ilc_controller.trial_record`, the fault texts in
:mod:`ilc_controller.state_faults`.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Sequence

import numpy as np

from .lffc import MRASFeedforward
from .state_faults import FaultLog
from .trial_inputs import (check_feedforward, delta_u_rows, joint_rows, per_joint_laws,
                           reference_arrays)
from .trial_record import CommandLaw, Phase, TrialRecord, lffc_parameter_signals

__all__ = ['TrialController']


class TrialController:
    """PD feedback plus the trial's feed-forward, answering one state at a time.

    Parameters
    ----------
    pd : the PD law (``command(e_m, e_dot_mps) -> A``), e.g. ``PDController``; or one
        per joint (a sequence, in ``joint_names`` order).
    lffc : the MRAS learning feed-forward of the LFFC trials (None: no LFFC trial
        can be armed); with several joints a sequence of one per joint. It is never
        reset here: its parameters carry over.
    current_limit_a : refuse a feed-forward with |Δu| above this [A] (> 0; inf = none),
        checked for every joint.
    joint_names : the joints, in order (default ``['slider']`` for one law; needed for
        several); a reference that names its joints must name these.

    Read-only attributes for the caller: ``trial``, ``phase``, ``active`` (armed and
    not finished), ``next_sample`` (the index of the state expected next),
    ``n_samples``, ``dt`` [s], ``dt_ns``, ``lffc_on``, ``counters``, ``faults``,
    ``joint_names``, ``n_joints``.
    """

    def __init__(self, pd: CommandLaw | Sequence[CommandLaw],
                 lffc: MRASFeedforward | Sequence[MRASFeedforward] | None = None,
                 current_limit_a: float = math.inf,
                 joint_names: Sequence[str] | None = None) -> None:
        limit = float(current_limit_a)
        if math.isnan(limit) or limit <= 0.0:
            raise ValueError(f'current_limit_a must be > 0 (inf = none), got {current_limit_a!r}')
        pds, lffcs, names = per_joint_laws(pd, lffc, joint_names)
        self.joint_names = names
        self.n_joints = len(pds)
        self.pds = pds
        self.pd: CommandLaw = pds[0]              # the one-joint names of the first joint
        self._command = pds[0].command
        self._commands = [p.command for p in pds]
        self.lffcs = lffcs
        self.lffc: MRASFeedforward | None = None if lffcs is None else lffcs[0]
        self.current_limit_a = limit
        self.trial = -1
        self.phase: Phase | None = None
        self.active = False
        self.next_sample = 0
        self.n_samples = 0
        self.dt = 0.0
        self.dt_ns = 0
        self.lffc_on = False
        self._fault_log = FaultLog()              # this trial's unexpected states
        self.counters = self._fault_log.counters
        #: Faults of the last ``receive`` calls, oldest first; the caller logs and clears.
        self.faults = self._fault_log.faults
        # The armed trial: (n_joints, N) arrays, their rows as python lists (the
        # cheapest per-sample indexing); the one-joint path uses row 0 directly.
        nj = self.n_joints
        self._R = self._FF = np.empty((nj, 0))
        self._r_ll: list[list[float]] = [[] for _ in range(nj)]
        self._rd_ll: list[list[float]] = [[] for _ in range(nj)]
        self._ff_ll: list[list[float]] = [[] for _ in range(nj)]
        self._r_l = self._r_ll[0]
        self._rd_l = self._rd_ll[0]
        self._ff_l = self._ff_ll[0]
        self._Y = self._V = self._U_FB = self._U = self._U_LFFC = np.empty((nj, 0))
        self._y = self._v = self._u_fb = self._u = self._u_lffc = np.empty(0)
        # LFFC regressor inputs ṙ, r̈ per joint and sample; normalised θ used at sample n
        self._lffc_rd_ll: list[list[float]] = [[] for _ in range(nj)]
        self._lffc_rdd_ll: list[list[float]] = [[] for _ in range(nj)]
        self._theta_ll: list[list[tuple[float, ...]]] = [[] for _ in range(nj)]
        self._lffc_rd = self._lffc_rd_ll[0]
        self._lffc_rdd = self._lffc_rdd_ll[0]
        self._lffc_theta = self._theta_ll[0]
        # (trial k, every joint's θ when LFFC trial k was first armed): a rerun's start
        self._lffc_start: tuple[int, list[tuple[float, float, float, float]]] | None = None

    # ------------------------------------------------------ once per trial
    def check_feedforward(self, values: np.ndarray, n_samples: int | None = None) -> float:
        """Return max |Δu| [A] (over every joint) of a feed-forward the controller can
        apply: (n_joints, N) values, or (N,) for one joint.

        ValueError naming what is wrong otherwise (shape, length, non-finite values,
        above the current limit; with several joints, the joint).
        """
        return check_feedforward(values, self.joint_names, self.current_limit_a, n_samples)

    def arm(self, trial: int, reference: Any, delta_u: np.ndarray | None, phase: Phase) -> None:
        """Start trial ``trial`` at sample 0 (abandons an active one).

        ``reference``: dt [s], position r [m], velocity ṙ [m/s] and, for an LFFC trial,
        acceleration r̈ [m/s²], (n_joints, N) each (N values for one joint; ``dt_ns``
        is used if it has one; ``joint_names``, if it has them, must be the
        controller's); ``delta_u``: Δu_k [A], the same shape (None = zeros; checked, not
        applied in an LFFC trial); ``phase``: PD, LFFC, ILC or EXCITATION. ValueError for a
        reference or feed-forward that does not fit, or an LFFC trial without an LFFC.
        The arrays are copied.
        """
        phase = Phase(phase)
        r, rd, dt, dt_ns = reference_arrays(reference, self.joint_names)
        n = r.shape[1]
        nj = self.n_joints
        ff = delta_u_rows(delta_u, self.joint_names, n, self.current_limit_a)
        lffc_on = phase is Phase.LFFC
        if lffc_on:
            if self.lffcs is None:
                raise ValueError(f'trial {trial} is an LFFC trial but the controller has no '
                                 'LFFC')
            rdd = joint_rows('reference acceleration', reference.acceleration, self.joint_names)
            self._lffc_snapshot(int(trial))
            for j, lffc in enumerate(self.lffcs):
                rd_ff, rdd_ff = lffc.reference_inputs(r[j], rd[j], rdd[j], dt)
                self._lffc_rd_ll[j][:] = rd_ff.tolist()
                self._lffc_rdd_ll[j][:] = rdd_ff.tolist()
                self._theta_ll[j][:] = [(0.0, 0.0, 0.0, 0.0)] * n
            self._U_LFFC = np.zeros((nj, n))
            self._u_lffc = self._U_LFFC[0]
        self.trial, self.phase, self.lffc_on = int(trial), phase, lffc_on
        self.n_samples, self.dt, self.dt_ns = n, dt, dt_ns
        self._R, self._FF = r, ff
        for j in range(nj):
            self._r_ll[j][:] = r[j].tolist()
            self._rd_ll[j][:] = rd[j].tolist()
            self._ff_ll[j][:] = ff[j].tolist()
        self._Y, self._V, self._U_FB, self._U = (np.zeros((nj, n)) for _ in range(4))
        self._y, self._v, self._u_fb, self._u = self._Y[0], self._V[0], self._U_FB[0], self._U[0]
        self._fault_log.reset()
        self.next_sample = 0
        self.active = True

    def _lffc_snapshot(self, trial: int) -> None:
        """LFFC trial ``trial`` armed: keep every joint's θ at its first arming, restore
        them at a later one (a rerun starts from the start-of-trial parameters).
        """
        assert self.lffcs is not None
        start = self._lffc_start
        if start is not None and start[0] == trial:
            for lffc, theta in zip(self.lffcs, start[1]):
                lffc.restore_normalized_parameters(theta)
        else:
            self._lffc_start = (trial, [lf.normalized_parameters for lf in self.lffcs])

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
            'r': self._R,
            'y': self._Y,
            'v': self._V,
            'e': self._R - self._Y,
            'u_fb': self._U_FB,
            'u_ff': self._FF,
            'u': self._U,
        }
        if self.lffc_on and self.lffcs is not None:
            signals['u_ff'] = self._U_LFFC
            signals['u_lffc'] = self._U_LFFC
            signals.update(lffc_parameter_signals(self.lffcs, self._theta_ll, n))
        return TrialRecord(self.trial, self.phase, self.dt, signals, replace(self.counters),
                           self.joint_names)

    # ------------------------------------------------------------ hot path
    def receive(self, stamp_ns: int, positions: Sequence[float],
                velocities: Sequence[float]) -> np.ndarray | None:
        """Classify a state of the active trial and answer it: the commands u [A] to
        send for it, one per joint (also a duplicate's repeated commands), or None
        (not answered).

        ``stamp_ns``: the state's stamp, n·dt [ns] from the trial's start;
        ``positions`` [m], ``velocities`` [m/s]: one value per joint, in
        ``joint_names`` order. Faults are counted and queued in ``faults``. Call only
        while ``active``.
        """
        if self.n_joints == 1:
            u = self.receive_one(stamp_ns, positions, velocities)
            return None if u is None else np.array((u,))
        return self._receive_n(stamp_ns, positions, velocities)

    def receive_one(self, stamp_ns: int, position: Sequence[float],
                    velocity: Sequence[float]) -> float | None:
        """:meth:`receive` of a one-joint controller, the command u [A] as a float (the
        fast path: pd_controller and the numpy closed loop with one joint use it).
        """
        n = self.next_sample
        if stamp_ns != n * self.dt_ns:
            repeat = self._unexpected(stamp_ns, position, velocity)
            return None if repeat is None else float(repeat[0])
        if len(position) != 1 or len(velocity) != 1:
            self._bad(n, f'{len(position)} position / {len(velocity)} velocity values, '
                         'expected 1 each')
            return None
        y = position[0]
        v = velocity[0]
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

    def answer(self, n: int, y: Any, v: Any) -> np.ndarray | None:
        """The commands u [A] for state n = ``next_sample`` with positions y [m] and
        velocities v [m/s] (one value each, or a float for one joint; None: not
        finite, a bad state); ``receive`` without the stamp.
        """
        if n != self.next_sample or not self.active:
            raise ValueError(f'sample {n} is not the expected one ({self.next_sample}, '
                             f'active {self.active})')
        ys = (y,) if np.ndim(y) == 0 else y
        vs = (v,) if np.ndim(v) == 0 else v
        return self.receive(n * self.dt_ns, ys, vs)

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

    def _receive_n(self, stamp_ns: int, positions: Sequence[float],
                   velocities: Sequence[float]) -> np.ndarray | None:
        """:meth:`receive` with several joints: each joint's PD (and LFFC) on its own
        error, the same arithmetic as the one-joint path.
        """
        n = self.next_sample
        if stamp_ns != n * self.dt_ns:
            return self._unexpected(stamp_ns, positions, velocities)
        nj = self.n_joints
        if len(positions) != nj or len(velocities) != nj:
            self._bad(n, f'{len(positions)} position / {len(velocities)} velocity values, '
                         f'expected {nj} each (joints {list(self.joint_names)})')
            return None
        ys = [float(p) for p in positions]
        vs = [float(p) for p in velocities]
        u_fb = [cmd(r[n] - y, rd[n] - v) for cmd, r, rd, y, v in
                zip(self._commands, self._r_ll, self._rd_ll, ys, vs)]
        lffcs = self.lffcs
        if self.lffc_on:
            assert lffcs is not None  # arm() refuses an LFFC trial without one
            u_ff = [lf.feedforward(rd[n], rdd[n]) for lf, rd, rdd in
                    zip(lffcs, self._lffc_rd_ll, self._lffc_rdd_ll)]
        else:
            u_ff = [ff[n] for ff in self._ff_ll]
        u = [a + b for a, b in zip(u_fb, u_ff)]
        if any(x - x != 0.0 for x in u):
            self._bad(n, f'non-finite positions {ys!r} m / velocities {vs!r} m/s'
                         + (f' or LFFC feed-forward {u_ff!r} A' if self.lffc_on else ''))
            return None
        self._Y[:, n] = ys
        self._V[:, n] = vs
        self._U_FB[:, n] = u_fb
        self._U[:, n] = u
        if self.lffc_on:
            assert lffcs is not None
            self._U_LFFC[:, n] = u_ff
            for j, lf in enumerate(lffcs):
                self._theta_ll[j][n] = lf.normalized_parameters
                lf.adapt(u_fb[j], self.dt)
        m = n + 1
        self.next_sample = m
        if m == self.n_samples:
            self.active = False
        return np.array(u)

    # ------------------------------------------------ cold path: faults
    def bad_state(self, what: str) -> None:
        """Count a state the caller refused before :meth:`receive` (e.g. it names other
        joints) as bad, with ``what`` in the queued fault; not answered, not stored.
        """
        self._bad(self.next_sample, what)

    def _bad(self, n: int, what: str) -> None:
        self._fault_log.bad(self.trial, n, what)

    def _unexpected(self, stamp_ns: int, position: Sequence[float],
                    velocity: Sequence[float]) -> np.ndarray | None:
        n = self.next_sample
        m, off_grid = divmod(stamp_ns, self.dt_ns)
        if off_grid:
            self._bad(n, f'stamp {stamp_ns / 1e9:.9f} s is not a multiple of dt')
            return None
        if n > 0 and m == n - 1:
            # A repeat of the state we answered (the plant resends state 0 while our
            # command may have been lost in discovery): answer it again, identically.
            nj = self.n_joints
            same = (len(position) == nj and len(velocity) == nj
                    and all(position[j] == self._Y[j, n - 1] and velocity[j] == self._V[j, n - 1]
                            for j in range(nj)))
            if not same:
                self._fault_log.conflict(self.trial, n - 1, position, self._Y[:, n - 1].tolist())
                return None
            self._fault_log.duplicate(self.trial, n - 1)
            return self._U[:, n - 1].copy()
        if m < n or m >= self.n_samples:
            self._fault_log.stale(self.trial, m, stamp_ns, n)
            return None
        # m > n: states n .. m−1 never arrived. Never integrate over the gap: mark the
        # lost samples NaN, the trial invalid, and answer state m so the loop goes on.
        lost = m - n
        self._fault_log.lost(self.trial, n, m)
        for buf in (self._Y, self._V, self._U_FB, self._U):
            buf[:, n:m] = np.nan
        if self.lffc_on:
            self._U_LFFC[:, n:m] = np.nan
            for theta in self._theta_ll:
                theta[n:m] = [(math.nan,) * 4] * lost
        self.next_sample = m
        return self.receive(stamp_ns, position, velocity)
