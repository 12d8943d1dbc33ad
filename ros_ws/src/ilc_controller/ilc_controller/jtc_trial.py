"""One ILC trial through a JointTrajectoryController (JTC): what is sent, what is learned.

Pure numpy (no rclpy); used by the ``jtc_learner`` node and ``scripts/learn_from_bag.py``.

Units: the feed-forward Δu lives in the joint's effort unit, N for a prismatic
joint (N·m for a revolute one), because that is what a JTC with an ``effort``
command interface adds to its PID output. The PD-type law
(:class:`ilc_controller.ilc.PDTypeILC`, linear in its signal, unchanged) learns from
the JTC's PD output rebuilt from the samples, s = p·e + d·ė [N] (kp = 1, kd_s in s,
as the lockstep graph learns from u_fb), or from the error e = r − y with gains in
N/m and N·s/m (:class:`JTCLearning`). For the slider, where the lockstep graph
works in motor current i [A], F = km·i with km the motor constant [N/A]: a gain of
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

from ilc_controller.ilc import ILCSettings, PDTypeILC
from ilc_controller.metrics import TrialMetrics, trial_metrics
from ilc_controller.resample import ResampledTrial

__all__ = ['EFFORT_LOOKAHEAD_SAMPLES', 'TrialCommand', 'effort_gain', 'trial_command',
           'delta_u_from_effort', 'trial_signals', 'JTCLearning']

#: Samples by which the JTC's effort feed-forward runs ahead of its error (see above).
EFFORT_LOOKAHEAD_SAMPLES = 1


def effort_gain(gain_per_ampere: float, motor_constant_n_per_a: float) -> float:
    """A gain in A/m (or A·s/m) of the current-driven slider as N/m (N·s/m): km·K."""
    return float(gain_per_ampere) * float(motor_constant_n_per_a)


@dataclass(frozen=True)
class TrialCommand:
    """The trajectory of one trial: point times [s] from its start (N), and per
    point and joint (N, J) positions [m], velocities [m/s], accelerations [m/s²]
    and the feed-forward effort [N].
    """

    names: tuple[str, ...]
    time_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray


def _column(x: np.ndarray, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.shape[0] != n:
        raise ValueError(f'{name} must have {n} rows (one per reference sample), got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name} holds non-finite values')
    return a


def trial_command(names: Sequence[str], dt: float, position: np.ndarray, velocity: np.ndarray,
                  acceleration: np.ndarray, delta_u: np.ndarray,
                  lookahead: int = EFFORT_LOOKAHEAD_SAMPLES,
                  release_s: float = 0.0) -> TrialCommand:
    """The trajectory for a trial with feed-forward Δu [N] (N, or (N, J)): the
    reference's points with point n's effort = Δu[n − lookahead] (held at Δu[0]),
    plus, when ``release_s`` > 0 [s], the release point (module docstring).
    """
    r = _column(position, np.asarray(position).shape[0], 'position')
    n = r.shape[0]
    du = _column(delta_u, n, 'delta_u')
    idx = np.clip(np.arange(n) - int(lookahead), 0, n - 1)
    t = np.arange(n) * float(dt)
    rd, rdd, eff = (_column(velocity, n, 'velocity'), _column(acceleration, n, 'acceleration'),
                    du[idx].copy())
    if release_s > 0.0:
        zero = np.zeros((1, r.shape[1]))
        t = np.append(t, t[-1] + float(release_s))
        r = np.vstack([r, r[-1:]])
        rd, rdd, eff = np.vstack([rd, zero]), np.vstack([rdd, zero]), np.vstack([eff, zero])
    return TrialCommand(tuple(names), t, r, rd, rdd, eff)


def delta_u_from_effort(effort: np.ndarray, lookahead: int = EFFORT_LOOKAHEAD_SAMPLES
                        ) -> np.ndarray:
    """Inverse of :func:`trial_command`'s shift: Δu[n] = effort[n + lookahead]
    (the last ``lookahead`` values held at the last point's effort).
    """
    e = np.asarray(effort, dtype=float)
    n = e.shape[0]
    idx = np.clip(np.arange(n) + int(lookahead), 0, n - 1)
    return e[idx].copy()


def trial_signals(reference_position: np.ndarray, reference_velocity: np.ndarray,
                  resampled: ResampledTrial, delta_u: np.ndarray, dt: float,
                  joint: int = 0) -> dict[str, np.ndarray]:
    """Trial data of one joint (the keys of the lockstep trial data the law and the
    store use): t [s], r [m], y [m], v [m/s], e = r − y [m], u_ff = Δu [N].
    """
    r = np.asarray(reference_position, dtype=float).reshape(resampled.t.size, -1)[:, joint]
    rd = np.asarray(reference_velocity, dtype=float).reshape(resampled.t.size, -1)[:, joint]
    y = resampled.position[:, joint].copy()
    v = resampled.velocity[:, joint].copy()
    du = np.asarray(delta_u, dtype=float).reshape(resampled.t.size, -1)[:, joint]
    return {'t': np.arange(r.size) * float(dt), 'r': r.copy(), 'y': y, 'v': v, 'e': r - y,
            'e_dot': rd - v, 'u_ff': du.copy()}


class JTCLearning:
    """PD-type ILC per joint, Δu_{k+1} = Q(Δu_k + L s_k) [N], from /joint_states alone.

    A JTC does not publish its PID output, so the learning signal is rebuilt from
    the resampled samples: 'feedback' uses s = p·e + d·ė (N), the PD output the JTC
    computed with its gains ``gains.<joint>.p/d`` (paper eq. 16: kp = 1, kd_s =
    m/(km·Kd) s, the lockstep graph's law unchanged); 'error' uses s = e with kp
    in N/m and kd_s in N·s/m.

    Args:
        settings: the law (kp, kd_s, lead, Q-filter, learning_signal).
        dt: reference sample time [s].
        pd_p, pd_d: the JTC's p [N/m] and d [N·s/m] (used by 'feedback').
    """

    def __init__(self, settings: ILCSettings, dt: float, pd_p: float = 0.0,
                 pd_d: float = 0.0) -> None:
        if settings.learning_signal == 'feedback' and not (pd_p > 0.0 or pd_d > 0.0):
            raise ValueError("learning from 'feedback' needs the JTC's gains p, d > 0 "
                             '(the PD output is rebuilt as p·e + d·ė)')
        self.ilc = PDTypeILC(settings, dt)
        self.pd_p = float(pd_p)
        self.pd_d = float(pd_d)

    def update(self, delta_u: np.ndarray, signals: dict[str, np.ndarray]
               ) -> tuple[np.ndarray, TrialMetrics]:
        """Δu_{k+1} [N] and the figures of trial k (one joint's signals; adds the
        rebuilt ``u_fb`` [N] to ``signals``).
        """
        signals['u_fb'] = self.pd_p * signals['e'] + self.pd_d * signals['e_dot']
        return (self.ilc.update(delta_u, signals),
                trial_metrics(signals['r'], signals['y']))
