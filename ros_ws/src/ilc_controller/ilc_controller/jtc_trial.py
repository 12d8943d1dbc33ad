"""One ILC trial through a JointTrajectoryController (JTC): what is sent, what is learned.

Pure numpy (no rclpy); used by the ``jtc_learner`` node and ``scripts/learn_from_bag.py``.

Several joints: signals are (n_joints, N) arrays (row j = joint j, also for one
joint; ``t`` is (N,)), the trajectory's points carry one value per joint, and one
law per joint learns from that joint's signals alone (decoupled), each with its
own settings and JTC gains.

Units: the feed-forward Δu lives in the joint's effort unit, N for a prismatic
joint (N·m for a revolute one), because that is what a JTC with an ``effort``
command interface adds to its PID output. The learner
(:class:`ilc_controller.learner.Learner`, the one of ilc_learner, any law but
model_free, one per joint) learns from the JTC's PD output rebuilt from the samples,
s = p·e + d·ė [N] (kp = 1, kd_s in s, as the lockstep graph learns from u_fb), or
from the error e = r − y with gains in N/m and N·s/m (:class:`JTCLearning`). For the
slider, where the lockstep graph works in motor current i [A], F = km·i with km the
motor constant [N/A]: a gain of
K [A/m] there is km·K [N/m] here (:func:`effort_gain`).

The JTC's look-ahead: in its update at trajectory time t the JTC adds the effort
sampled at ``t + update_period`` (its ``command_next_``, ros2_controllers PR #1200)
to ``PID(r(t) − y(t), ṙ(t) − v(t))``. So that Δu[n] acts during sample n, as in the
lockstep loop, point n of the trajectory carries Δu[n − 1]
(:data:`EFFORT_LOOKAHEAD_SAMPLES` = 1; point 0 carries Δu[0]).

The release point: past its last point a JTC holds that point, effort included.
The trial's last Δu (which e.g. cancels a process force during the trial) would
then push the idle machine off its position until the next trial starts, so the
trajectory ends with one more point ``release_s`` after the reference's last: the
same position, velocity and acceleration 0, effort 0 (the JTC ramps the effort
linearly to 0 over ``release_s`` while its PD holds the position).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ilc_controller.learner import Learner, LearnerConfig, Log, TrialInput
from ilc_controller.metrics import TrialMetrics, joint_metrics, trial_metrics
from ilc_controller.resample import ResampledTrial
from ilc_controller.trial_store import TrialStore

__all__ = ['EFFORT_LOOKAHEAD_SAMPLES', 'TrialCommand', 'effort_gain', 'trial_command',
           'delta_u_from_effort', 'trial_signals', 'JTCLearning']

#: Samples by which the JTC's effort feed-forward runs ahead of its error (see above).
EFFORT_LOOKAHEAD_SAMPLES = 1


def effort_gain(gain_per_ampere: float, motor_constant_n_per_a: float) -> float:
    """A gain in A/m (or A·s/m) of the current-driven slider as N/m (N·s/m): km·K."""
    return float(gain_per_ampere) * float(motor_constant_n_per_a)


@dataclass(frozen=True)
class TrialCommand:
    """The trajectory of one trial, per point as the message carries it: point
    times [s] from its start (M), and (M, n_joints) positions [m], velocities
    [m/s], accelerations [m/s²] and the feed-forward effort [N].
    """

    names: tuple[str, ...]
    time_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray


def joint_rows(x: np.ndarray, n_samples: int, name: str, n_joints: int | None = None
               ) -> np.ndarray:
    """A per-joint signal as (n_joints, N) float64: (N,) is one joint.

    Raises:
        ValueError: another shape, non-finite values.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim != 2 or a.shape[1] != n_samples or (n_joints is not None
                                                  and a.shape[0] != n_joints):
        want = f'({n_joints if n_joints is not None else "n_joints"}, {n_samples})'
        raise ValueError(f'{name} must be {want} (joints × reference samples), got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name} holds non-finite values')
    return a


def trial_command(names: Sequence[str], dt: float, position: np.ndarray, velocity: np.ndarray,
                  acceleration: np.ndarray, delta_u: np.ndarray,
                  lookahead: int = EFFORT_LOOKAHEAD_SAMPLES,
                  release_s: float = 0.0) -> TrialCommand:
    """The trajectory for a trial: the reference r, ṙ, r̈ and the feed-forward Δu [N]
    ((n_joints, N) each, or (N,) for one joint) as points with point n's effort =
    Δu[n − lookahead] (held at Δu[0]), plus, when ``release_s`` > 0 [s], the release
    point (module docstring).
    """
    n = np.asarray(position).shape[-1]
    r = joint_rows(position, n, 'position', len(names))
    j = r.shape[0]
    rd = joint_rows(velocity, n, 'velocity', j)
    rdd = joint_rows(acceleration, n, 'acceleration', j)
    du = joint_rows(delta_u, n, 'delta_u', j)
    idx = np.clip(np.arange(n) - int(lookahead), 0, n - 1)
    t = np.arange(n) * float(dt)
    r, rd, rdd, eff = r.T.copy(), rd.T.copy(), rdd.T.copy(), du[:, idx].T.copy()
    if release_s > 0.0:
        zero = np.zeros((1, j))
        t = np.append(t, t[-1] + float(release_s))
        r = np.vstack([r, r[-1:]])
        rd, rdd, eff = np.vstack([rd, zero]), np.vstack([rdd, zero]), np.vstack([eff, zero])
    return TrialCommand(tuple(names), t, r, rd, rdd, eff)


def delta_u_from_effort(effort: np.ndarray, lookahead: int = EFFORT_LOOKAHEAD_SAMPLES
                        ) -> np.ndarray:
    """Inverse of :func:`trial_command`'s shift on (n_joints, N) (or (N,)) effort:
    Δu[n] = effort[n + lookahead] (the last ``lookahead`` values held at the last
    point's effort).
    """
    e = np.asarray(effort, dtype=float)
    n = e.shape[-1]
    idx = np.clip(np.arange(n) + int(lookahead), 0, n - 1)
    return e[..., idx].copy()


def trial_signals(reference_position: np.ndarray, reference_velocity: np.ndarray,
                  resampled: ResampledTrial, delta_u: np.ndarray, dt: float
                  ) -> dict[str, np.ndarray]:
    """Trial data (the keys of the lockstep trial data the law and the store use),
    (n_joints, N) per joint in the resampled joints' order, ``t`` (N,): t [s], r [m],
    y [m], v [m/s], e = r − y [m], e_dot = ṙ − v [m/s], u_ff = Δu [N].
    """
    n_joints, n = resampled.position.shape
    r = joint_rows(reference_position, n, 'reference position', n_joints)
    rd = joint_rows(reference_velocity, n, 'reference velocity', n_joints)
    y = resampled.position.copy()
    v = resampled.velocity.copy()
    du = joint_rows(delta_u, n, 'delta_u', n_joints)
    return {'t': np.arange(n) * float(dt), 'r': r.copy(), 'y': y, 'v': v, 'e': r - y,
            'e_dot': rd - v, 'u_ff': du.copy()}


class JTCLearning:
    """ILC per joint through a JTC, Δu_{k+1} [N] from /joint_states alone: the
    :class:`ilc_controller.learner.Learner` of ``config`` (any law of
    ``jtc_learner_params.JTC_LAWS``) fed with the JTC's PD output rebuilt.

    A JTC does not publish its PID output, so the learning signal is rebuilt from
    the resampled samples: 'feedback' uses u_fb = p·e + d·ė (N), the PD output the JTC
    computed with its gains ``gains.<joint>.p/d`` (paper eq. 16: kp = 1, kd_s =
    m/(km·Kd) s, the lockstep graph's law unchanged); 'error' uses s = e with kp
    in N/m and kd_s in N·s/m. One law per joint, on that joint's signals alone.

    Args:
        config: the learner (``learner.learner_config`` of jtc_learner's parameters).
        dt: reference sample time [s].
        pd_p, pd_d: the JTC's p [N/m] and d [N·s/m] per joint (in ``config.joints``
            order; used by 'feedback').
        store, log: the learner's trial store and log (see ``Learner``).
    """

    def __init__(self, config: LearnerConfig, dt: float, pd_p: Sequence[float],
                 pd_d: Sequence[float], store: TrialStore | None = None,
                 log: Log | None = None) -> None:
        n = len(config.joints)
        if len(pd_p) != n or len(pd_d) != n:
            raise ValueError(f'{len(pd_p)} p and {len(pd_d)} d gains for the {n} joints '
                             f'{list(config.joints)}: give one of each per joint')
        self.pd_p = [float(x) for x in pd_p]
        self.pd_d = [float(x) for x in pd_d]
        for j, st in enumerate(config.settings):
            if getattr(st, 'learning_signal', 'error') == 'feedback' and not (
                    self.pd_p[j] > 0.0 or self.pd_d[j] > 0.0):
                raise ValueError("learning from 'feedback' needs the JTC's gains p, d > 0 "
                                 f'(the PD output is rebuilt as p·e + d·ė; joint '
                                 f'{config.joints[j]})')
        self.dt = float(dt)
        self.learner = Learner(config, store, log) if log else Learner(config, store)
        self.learner.make_laws(self.dt)   # ValueError now for settings that do not fit dt

    @property
    def n_joints(self) -> int:
        """Joints learned (one law each)."""
        return len(self.learner.config.joints)

    def update(self, delta_u: np.ndarray, signals: dict[str, np.ndarray],
               hold: np.ndarray | None = None
               ) -> tuple[np.ndarray, TrialMetrics, list[TrialMetrics]]:
        """Δu_{k+1} [N] (n_joints, N) from the Δu_k applied and trial k's signals
        (:func:`trial_signals`), the figures of trial k over all joints and per
        joint; adds the rebuilt ``u_fb`` [N] (n_joints, N) to ``signals``. The first
        call starts the learner at this trial; ValueError: the learner refused it.
        ``hold`` (N,) bool: samples filled, not measured (``ResampledTrial.filled``): not
        learned from, not in the figures.
        """
        e = joint_rows(signals['e'], np.shape(signals['e'])[-1], 'e', self.n_joints)
        n = e.shape[1]
        e_dot = joint_rows(signals['e_dot'], n, 'e_dot', self.n_joints)
        du = joint_rows(delta_u, n, 'delta_u', self.n_joints)
        signals['u_fb'] = np.array(self.pd_p)[:, None] * e + np.array(self.pd_d)[:, None] * e_dot
        lrn = self.learner
        if lrn.expected is None:
            lrn.start(n, self.dt, du)
        assert lrn.expected is not None
        out = lrn.learn(TrialInput(lrn.expected, {key: value for key, value in signals.items()
                                                  if key != 't'}, lrn.config.joints,
                                   hold=hold))
        if not out.accepted:
            raise ValueError(out.reason)
        r, y = np.atleast_2d(signals['r']), np.atleast_2d(signals['y'])
        if hold is not None and not np.all(hold):
            r, y = r[:, ~np.asarray(hold, dtype=bool)], y[:, ~np.asarray(hold, dtype=bool)]
        return out.delta_u, trial_metrics(r, y), joint_metrics(r, y)
