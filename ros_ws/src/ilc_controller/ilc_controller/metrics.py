"""Tracking-error figures of a trial (pure numpy, no rclpy)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ['TrialMetrics', 'trial_metrics', 'joint_metrics', 'StartSplit', 'start_split',
           'START_WINDOW_S']

#: Length of the trial's start window of :func:`start_split` [s]. The plant starts
#: every trial at rest; when the reference does not, the error it leaves is an initial-
#: condition transient of the PD loop, which decays as exp(−ζ·ω_n·t): for the default
#: 10 Hz, ζ = 0.7 loop (ζ·ω_n = 44 /s) 0.2 s is 8.8 time constants, enough for a
#: 3.7e-3 m start error (sinusoid 0.05 m, 2 Hz, no fade-in) to fall below 1e-6 m.
START_WINDOW_S = 0.2


class TrialMetrics(NamedTuple):
    """Figures of the tracking error e_n = r_n − y_n over the N samples of a trial.

    Attributes
    ----------
    max_abs_error_m : max_n |e_n| [m].
    rms_error_m : sqrt(mean_n e_n²) [m].
    sum_abs_error_m : the paper's ε = Σ_n |e_n| (eq. 7) [m].
    """

    max_abs_error_m: float
    rms_error_m: float
    sum_abs_error_m: float


def trial_metrics(r: np.ndarray, y: np.ndarray) -> TrialMetrics:
    """Figures of e = r − y for reference r [m] and measured output y [m]: 1-D arrays
    of equal, non-zero length (one joint), or (n_joints, N) arrays, then the figures
    over every joint's samples (max|e| the largest of the joints', RMS over n·N).
    """
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    if r.ndim not in (1, 2) or r.shape != y.shape or r.size == 0:
        raise ValueError(f'r and y must be non-empty 1-D or (n_joints, N) arrays of equal '
                         f'shape, got shapes {r.shape} and {y.shape}')
    e = r - y
    a = np.abs(e)
    return TrialMetrics(float(a.max()), float(np.sqrt(np.mean(e * e))), float(a.sum()))


def joint_metrics(r: np.ndarray, y: np.ndarray) -> list[TrialMetrics]:
    """:func:`trial_metrics` of each joint of (n_joints, N) arrays r, y [m] (a 1-D pair
    is one joint).
    """
    r2 = np.atleast_2d(np.asarray(r, dtype=float))
    y2 = np.atleast_2d(np.asarray(y, dtype=float))
    if r2.ndim != 2 or r2.shape != y2.shape:
        raise ValueError(f'r and y must be (n_joints, N) arrays of equal shape, got shapes '
                         f'{np.shape(r)} and {np.shape(y)}')
    return [trial_metrics(rj, yj) for rj, yj in zip(r2, y2)]


class StartSplit(NamedTuple):
    """The tracking error e = r − y split at ``window_s`` into the start of the trial
    and the rest.

    A reference that does not start at rest (ṙ(0) ≠ 0, or r(0) away from the plant's
    initial position) leaves an error at the start of every trial that ILC cannot
    remove (e_0 cannot change at all, the next samples only with very large currents);
    the convergence analysis predicts it stays. ``max_abs_error_start_m`` is that part,
    the ``rest`` figures are what learning can act on.

    Attributes
    ----------
    window_s : the start window [s]: samples t_n = n·dt < window_s.
    max_abs_error_start_m : max|e| over the start window [m].
    max_abs_error_rest_m : max|e| over t_n >= window_s [m] (nan if the trial is shorter).
    rms_error_rest_m : RMS of e over t_n >= window_s [m] (nan if the trial is shorter).
    """

    window_s: float
    max_abs_error_start_m: float
    max_abs_error_rest_m: float
    rms_error_rest_m: float


def start_split(r: np.ndarray, y: np.ndarray, dt: float,
                window_s: float = START_WINDOW_S) -> StartSplit:
    """Split the error of reference r [m] and output y [m] sampled at ``dt`` [s] at
    ``window_s`` [s] (> 0) into the trial's start and the rest (see :class:`StartSplit`);
    (n_joints, N) arrays give the figures over every joint.
    """
    trial_metrics(r, y)  # same checks on r and y
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    if not (np.isfinite(window_s) and window_s > 0.0):
        raise ValueError(f'window_s must be finite and > 0, got {window_s!r}')
    e = np.asarray(r, dtype=float) - np.asarray(y, dtype=float)
    m = int(np.count_nonzero(np.arange(e.shape[-1]) * dt < window_s))
    start, rest = e[..., :m], e[..., m:]
    if rest.size == 0:
        return StartSplit(float(window_s), float(np.abs(start).max()), math.nan, math.nan)
    return StartSplit(float(window_s), float(np.abs(start).max()), float(np.abs(rest).max()),
                      float(np.sqrt(np.mean(rest * rest))))
