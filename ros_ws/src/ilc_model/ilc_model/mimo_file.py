"""A MIMO plant of one's own as a model file (pure numpy / PyYAML).

The map Δu (m inputs) → y (p outputs) as a state space, for the MIMO laws
(``mimo_norm_optimal``, ``mimo_gradient``, ``mimo_inverse``), which take it as the
``mimo_model.MimoModel`` they learn on:

    mimo_plant:
      a: [[-0.016, 0.0], [0.0, -0.011]]      # n×n
      b: [[0.083, 0.0], [0.0, 0.063]]        # n×m
      c: [[0.5, 0.0], [0.0, 0.5]]            # p×n
      d: [[0.0, 0.0], [0.0, 0.0]]            # p×m (optional: zeros)
      dt: 0                                  # sample time [s]; 0 or omitted: continuous
    joint_names: [tank_1, tank_2]            # optional: the joint of each input/output

A continuous model is converted by zero-order hold at the trial's sample time; a
discrete one's ``dt`` must equal the trial's. The map is used as it is: a plant without
feedback, or a loop the user closed already (there is no ``controller`` section).
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .errors import ModelFileError

__all__ = ['MIMO_KEY', 'is_mimo', 'mimo_file_model', 'refuse_mimo']

#: The top-level key of a MIMO plant file.
MIMO_KEY = 'mimo_plant'
_TOP_KEYS = (MIMO_KEY, 'joint_names')
_PLANT_KEYS = ('a', 'b', 'c', 'd', 'dt')


def is_mimo(doc: Any) -> bool:
    """The parsed document is a MIMO plant file."""
    return isinstance(doc, Mapping) and MIMO_KEY in doc


def refuse_mimo(doc: Any, where: str) -> None:
    """ModelFileError when ``doc`` is a MIMO plant file where a one-joint loop is read."""
    if is_mimo(doc):
        raise ModelFileError(f'{where}: a MIMO plant ({MIMO_KEY}) is the model of the MIMO '
                             'laws only (model_file of mimo_norm_optimal, mimo_gradient, '
                             'mimo_inverse); this reads a one-joint loop')


def _matrix(section: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    try:
        arr = np.atleast_2d(np.asarray(section[key], dtype=float))
    except (TypeError, ValueError):
        raise ModelFileError(f'{where}: {MIMO_KEY}.{key} must be a matrix of numbers') from None
    if arr.ndim != 2 or not np.all(np.isfinite(arr)):
        raise ModelFileError(f'{where}: {MIMO_KEY}.{key} must be a finite 2-D matrix')
    return arr


def mimo_file_model(doc: Mapping[str, Any], dt: float, where: str = 'model') -> Any:
    """The ``MimoModel`` of a MIMO plant document at the trial's sample time ``dt`` [s]
    (module docstring); ModelFileError naming what is wrong.
    """
    from .discretise import zoh
    from .mimo_model import MimoModel
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    plant = doc[MIMO_KEY]
    if not isinstance(plant, Mapping):
        raise ModelFileError(f'{where}: {MIMO_KEY} must be a mapping of a, b, c[, d, dt]')
    unknown += [f'{MIMO_KEY}.{k}' for k in sorted(set(plant) - set(_PLANT_KEYS))]
    missing = [k for k in ('a', 'b', 'c') if k not in plant]
    if unknown or missing:
        raise ModelFileError(f'{where}: ' + (f'unknown keys {unknown}' if unknown else '')
                             + ('; ' if unknown and missing else '')
                             + (f'missing {MIMO_KEY}.{missing}' if missing else ''))
    a, b, c = (_matrix(plant, k, where) for k in ('a', 'b', 'c'))
    d = _matrix(plant, 'd', where) if 'd' in plant else np.zeros((c.shape[0], b.shape[1]))
    model_dt = float(plant.get('dt', 0.0) or 0.0)
    n = a.shape[0]
    if a.shape != (n, n) or b.shape[0] != n or c.shape[1] != n \
            or d.shape != (c.shape[0], b.shape[1]):
        raise ModelFileError(f'{where}: shapes a {a.shape}, b {b.shape}, c {c.shape}, '
                             f'd {d.shape} do not fit (n×n, n×m, p×n, p×m)')
    if model_dt == 0.0:
        a, b = zoh(a, b, dt)
    elif abs(model_dt - dt) > 1e-9 * dt:
        raise ModelFileError(f'{where}: the model sample time {model_dt!r} s differs from '
                             f'the trial sample time {dt!r} s')
    names = doc.get('joint_names') or ()
    if names and len(names) != b.shape[1]:
        raise ModelFileError(f'{where}: {len(names)} joint_names for {b.shape[1]} inputs')
    try:
        return MimoModel(a, b, c, d, dt, name=f'{where} (mimo_plant)', joint_names=tuple(names))
    except ValueError as exc:
        raise ModelFileError(f'{where}: {exc}') from None
