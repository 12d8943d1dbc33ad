"""Tracking-error figures of a trial (pure numpy, no rclpy)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ['TrialMetrics', 'trial_metrics']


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
    """Figures of e = r − y for reference r [m] and measured output y [m]
    (1-D arrays of equal, non-zero length)."""
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    if r.ndim != 1 or r.shape != y.shape or r.size == 0:
        raise ValueError(f'r and y must be non-empty 1-D arrays of equal length, '
                         f'got shapes {r.shape} and {y.shape}')
    e = r - y
    a = np.abs(e)
    return TrialMetrics(float(a.max()), float(np.sqrt(np.mean(e * e))), float(a.sum()))
