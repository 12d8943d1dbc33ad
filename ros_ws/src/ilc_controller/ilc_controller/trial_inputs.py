"""The checks of what a trial is armed with (pure numpy, no rclpy): the reference and
the feed-forward Δu_k as (n_joints, N) arrays, refused with a ValueError naming what is
wrong; :class:`ilc_controller.trial_controller.TrialController` arms from them.

A feed-forward whose magnitude exceeds the current limit is refused, never clipped:
the drive (slider_sim) saturates the current, a feed-forward it cannot apply is a
fault.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence, cast

import numpy as np

from ilc_motion_common.topics import SLIDER_JOINT

from .lffc import MRASFeedforward
from .trial_record import CommandLaw

__all__ = ['ArmedReference', 'per_joint_laws', 'joint_rows', 'check_feedforward',
           'reference_arrays', 'delta_u_rows']


class ArmedReference(NamedTuple):
    """A checked reference: r [m], ṙ [m/s] as (n_joints, N) copies, dt [s], dt_ns."""

    r: np.ndarray
    rd: np.ndarray
    dt: float
    dt_ns: int


def per_joint_laws(pd: CommandLaw | Sequence[CommandLaw],
                   lffc: MRASFeedforward | Sequence[MRASFeedforward] | None,
                   joint_names: Sequence[str] | None
                   ) -> tuple[list[CommandLaw], list[MRASFeedforward] | None, tuple[str, ...]]:
    """The PD laws, the LFFCs (None: none) and the joint names of a controller, one
    each per joint (a single law or LFFC for one joint; ``joint_names`` None: the
    slider's one joint). ValueError when they do not match.
    """
    pds: list[CommandLaw] = (list(cast(Sequence[CommandLaw], pd))
                             if isinstance(pd, (list, tuple)) else [cast(CommandLaw, pd)])
    if not pds:
        raise ValueError('give one PD law per joint, got none')
    if joint_names is None:
        if len(pds) > 1:
            raise ValueError(f'{len(pds)} PD laws: give the joint_names')
        joint_names = (SLIDER_JOINT,)
    names = tuple(str(j) for j in joint_names)
    if len(names) != len(pds) or len(set(names)) != len(names):
        raise ValueError(f'joint_names {list(names)}: expected {len(pds)} distinct names, '
                         'one per PD law')
    lffcs: list[MRASFeedforward] | None = None
    if lffc is not None:
        lffcs = (list(cast(Sequence[MRASFeedforward], lffc))
                 if isinstance(lffc, (list, tuple)) else [cast(MRASFeedforward, lffc)])
        if len(lffcs) != len(pds):
            raise ValueError(f'{len(lffcs)} LFFCs for {len(pds)} joints {list(names)}')
    return pds, lffcs, names


def joint_rows(name: str, values: Any, joint_names: Sequence[str]) -> np.ndarray:
    """``values`` as an (n_joints, N) float64 copy (1-D accepted for one joint)."""
    nj = len(joint_names)
    arr = np.array(values, dtype=np.float64)
    if arr.ndim == 1 and nj == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[0] != nj:
        raise ValueError(f'{name} has shape {arr.shape}, expected ({nj}, N): '
                         f'one row per joint {list(joint_names)}')
    return arr


def check_feedforward(values: Any, joint_names: Sequence[str], current_limit_a: float,
                      n_samples: int | None = None) -> float:
    """Return max |Δu| [A] (over every joint) of a feed-forward a controller of
    ``joint_names`` with ``current_limit_a`` [A] can apply: (n_joints, N) values, or
    (N,) for one joint.

    ValueError naming what is wrong otherwise (shape, length, non-finite values,
    above the current limit; with several joints, the joint).
    """
    nj = len(joint_names)
    values = np.asarray(values, dtype=np.float64)
    rows = values.reshape(1, -1) if values.ndim == 1 and nj == 1 else values
    if rows.ndim != 2 or rows.shape[0] != nj:
        raise ValueError(f'shape {values.shape}, expected ({nj}, N): one row '
                         f'per joint {list(joint_names)}')
    if n_samples is not None and rows.shape[1] != n_samples:
        raise ValueError(f'{rows.shape[1]} values, the reference has {n_samples}'
                         + (' per joint' if nj > 1 else ''))
    several = nj > 1
    peak = 0.0
    for joint, row in zip(joint_names, rows):
        where = f'joint {joint}: ' if several else ''
        if not np.all(np.isfinite(row)):
            raise ValueError(f'{where}non-finite values')
        p = float(np.max(np.abs(row), initial=0.0))
        if p > current_limit_a:
            raise ValueError(f'{where}max |Δu| {p:.3e} A exceeds the current limit '
                             f'{current_limit_a:g} A (current_limit_a)')
        peak = max(peak, p)
    return peak


def reference_arrays(reference: Any, joint_names: Sequence[str]) -> ArmedReference:
    """The checked reference: ``reference`` has dt [s], position r [m] and velocity
    ṙ [m/s], (n_joints, N) each (N values for one joint); ``dt_ns`` is used if it has
    one; ``joint_names``, if it has them, must be these.
    """
    names = getattr(reference, 'joint_names', None)
    if names is not None and tuple(names) != tuple(joint_names):
        raise ValueError(f'the reference is for joints {list(names)}, the controller '
                         f'for {list(joint_names)}')
    r = joint_rows('reference position', reference.position, joint_names)
    rd = joint_rows('reference velocity', reference.velocity, joint_names)
    n = r.shape[1]
    if rd.shape != r.shape or n == 0:
        raise ValueError(f'reference: {n} positions and {rd.shape[1]} velocities, expected '
                         'N > 0 of each')
    dt = float(reference.dt)
    dt_ns = int(getattr(reference, 'dt_ns', round(dt * 1e9)))
    if not (math.isfinite(dt) and dt > 0.0 and dt_ns > 0):
        raise ValueError(f'reference dt must be > 0, got {reference.dt!r}')
    return ArmedReference(r, rd, dt, dt_ns)


def delta_u_rows(delta_u: Any, joint_names: Sequence[str], n: int,
                 current_limit_a: float) -> np.ndarray:
    """Δu_k [A] as a checked (n_joints, n) copy (None = zeros; (n,) for one joint)."""
    nj = len(joint_names)
    if delta_u is None:
        return np.zeros((nj, n))
    ff = np.array(delta_u, dtype=np.float64)
    if ff.shape != (nj, n) and not (nj == 1 and ff.shape == (n,)):
        raise ValueError(f'delta_u must have {n} values'
                         + (f' for each of {nj} joints' if nj > 1 else '')
                         + f', got shape {ff.shape}')
    ff = ff.reshape(nj, n)
    check_feedforward(ff, joint_names, current_limit_a, n)
    return ff
