"""Common interface of the learning laws (pure numpy, no rclpy).

Every law has ``update(delta_u, trial) -> Δu_{k+1}`` [A] like ``pd_type.PDTypeLaw``:
``delta_u`` the feed-forward applied in trial k, ``trial`` the trial_data signals
(keys 't', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u'). The returned Δu is projected
onto |Δu| <= ``current_limit_a`` (inf = no limit); ``limit_active`` says whether
the projection changed any sample in the last update and ``limited_samples`` how
many.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ilc_model.design_model import FixedModel, ModelSource

__all__ = ['LearningLaw', 'ModelBasedLaw', 'check_number', 'check_dt', 'trial_signal',
           'ModelSource', 'FixedModel']


def check_number(owner: str, name: str, value: Any, low: float | None = None,
                 low_inclusive: bool = True, high: float | None = None,
                 high_inclusive: bool = True) -> float:
    """``value`` as a float, or ValueError naming ``owner.name`` (not a number, not
    finite, or outside [low, high] / (low, high) as the flags say).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f'{owner}.{name} must be a number, got {value!r}')
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f'{owner}.{name} must be finite, got {value!r}')
    if low is not None and (v < low or (v == low and not low_inclusive)):
        raise ValueError(f'{owner}.{name} must be {">=" if low_inclusive else ">"} {low:g}, '
                         f'got {value!r}')
    if high is not None and (v > high or (v == high and not high_inclusive)):
        raise ValueError(f'{owner}.{name} must be {"<=" if high_inclusive else "<"} {high:g}, '
                         f'got {value!r}')
    return v


def check_dt(dt: Any) -> float:
    """The sample time [s] as a float, or ValueError."""
    if isinstance(dt, bool) or not (isinstance(dt, (int, float, np.floating))
                                    and math.isfinite(dt) and dt > 0.0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    return float(dt)


def trial_signal(trial: Mapping[str, np.ndarray], key: str, n: int, law: str) -> np.ndarray:
    """``trial[key]`` as a finite float array of ``n`` samples, or ValueError."""
    if key not in trial:
        raise ValueError(f'trial data has no {key!r} signal (needed by the {law} law); '
                         f'keys: {sorted(trial)}')
    x = np.asarray(trial[key], dtype=float)
    if x.shape != (n,):
        raise ValueError(f'trial {key!r} has shape {x.shape}, Δu has {n} samples')
    if not np.all(np.isfinite(x)):
        raise ValueError(f'trial {key!r} has non-finite values')
    return x


class LearningLaw:
    """Base of the laws: the current-limit projection and its flag."""

    name = 'law'
    #: the law needs an extra excitation trial before each update (model-free)
    needs_excitation = False

    def __init__(self, dt: float, current_limit_a: float = math.inf) -> None:
        self.dt = check_dt(dt)
        lim = current_limit_a
        if isinstance(lim, bool) or not isinstance(lim, (int, float, np.integer, np.floating)) \
                or math.isnan(lim) or lim <= 0.0:
            raise ValueError(f'current_limit_a must be > 0 A (inf = none), got {lim!r}')
        self.current_limit_a = float(lim)
        self.limit_active = False
        self.limited_samples = 0

    def _check_delta_u(self, delta_u: np.ndarray) -> np.ndarray:
        du = np.asarray(delta_u, dtype=float)
        if du.ndim != 1 or du.size == 0:
            raise ValueError(f'delta_u must be a non-empty 1-D array, got shape {du.shape}')
        if not np.all(np.isfinite(du)):
            raise ValueError('delta_u contains non-finite values')
        return du

    def _project(self, du: np.ndarray) -> np.ndarray:
        """Clip to ±current_limit_a [A]; sets limit_active / limited_samples."""
        lim = self.current_limit_a
        if math.isinf(lim):
            self.limit_active, self.limited_samples = False, 0
            return du
        over = np.abs(du) > lim
        self.limited_samples = int(np.count_nonzero(over))
        self.limit_active = self.limited_samples > 0
        return np.clip(du, -lim, lim) if self.limit_active else du

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} [A] from Δu_k [A] and the data of trial k."""
        raise NotImplementedError  # pragma: no cover


class ModelBasedLaw(LearningLaw):
    """A law with a design model: ``self.source`` (a ``ModelSource``; a bare model is
    wrapped in ``FixedModel``), whose sample time must equal ``dt``.
    """

    def __init__(self, settings: Any, model: Any, dt: float,
                 current_limit_a: float = math.inf) -> None:
        super().__init__(dt, current_limit_a)
        self.settings = settings
        self.source: ModelSource = model if isinstance(model, ModelSource) else FixedModel(model)
        self.source.check_dt(self.dt)
