"""Design models from a user's YAML file (pure Python: python-control, numpy).

The file gives the plant (current [A] → position [m]) and, optionally, the
feedback controller (error e = r − y [m] → current [A]); the learning laws and
the analysis then use the closed loop Δu → y = P/(1 + C P) (the feed-forward is
added at the plant input). Without ``controller`` the plant model is used as the
map Δu → y as it is (a plant without feedback, or a loop the user closed already).

    plant:                       # a state-space model ...
      a: [[1.0, 0.001], [0.0, 0.99]]
      b: [[0.0], [0.019]]
      c: [[1.0, 0.0]]
      d: [[0.0]]
      dt: 0.001                  # sample time [s]; omit (or 0) for a continuous model
    controller:                  # ... or a transfer function (num, den: descending powers)
      num: [207.8]
      den: [1.0]
      dt: 0.001

Continuous models are converted by zero-order hold at the trial's sample time
(``control.c2d``); a discrete model's ``dt`` must equal the trial's. Errors (before
any trial): unknown keys, wrong shapes (the model must be SISO: b n×1, c 1×n, d 1×1),
non-finite entries, a sample time that differs from the trial's, an unstable
closed loop.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .laws.model import DesignModel

__all__ = ['ModelFileError', 'load_design_model', 'design_model_from_mapping', 'control_system']

_SS_KEYS = {'a', 'b', 'c', 'd', 'dt'}
_TF_KEYS = {'num', 'den', 'dt'}


class ModelFileError(ValueError):
    """A model file that cannot be used (the message names the file and the key)."""


def _matrix(where: str, key: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f'{where}.{key} must be a {"matrix" if ndim == 2 else "list"} of '
                             f'numbers, got {value!r}') from None
    if ndim == 2 and arr.ndim == 1 and key in ('b', 'c', 'd'):
        arr = arr.reshape(-1, 1) if key == 'b' else arr.reshape(1, -1)
    if ndim == 2 and arr.ndim == 0 and key == 'd':
        arr = arr.reshape(1, 1)
    if arr.ndim != ndim:
        raise ModelFileError(f'{where}.{key} must be {ndim}-D, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f'{where}.{key} has non-finite entries')
    return arr


def _sample_time(where: str, section: Mapping[str, Any]) -> float:
    dt = section.get('dt', 0.0)
    if dt is None:
        return 0.0
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt < 0:
        raise ModelFileError(f'{where}.dt must be a number >= 0 [s] (0 = continuous), got {dt!r}')
    return float(dt)


def control_system(where: str, section: Any, dt: float):
    """A python-control LTI system (discrete at ``dt`` [s]) from one model section."""
    import control
    if not isinstance(section, Mapping):
        raise ModelFileError(f'{where} must be a mapping (a, b, c, d[, dt] or num, den[, dt])')
    keys = set(section)
    if keys & {'a', 'b', 'c', 'd'}:
        kind, allowed = 'state_space', _SS_KEYS
    elif keys & {'num', 'den'}:
        kind, allowed = 'transfer_function', _TF_KEYS
    else:
        raise ModelFileError(f'{where}: give a state space (a, b, c, d) or a transfer function '
                             f'(num, den); keys: {sorted(keys)}')
    unknown = sorted(keys - allowed)
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} for a {kind} (known: '
                             f'{sorted(allowed)})')
    missing = sorted((allowed - {'dt'}) - keys)
    if missing:
        raise ModelFileError(f'{where}: missing {missing}')
    ts = _sample_time(where, section)
    if kind == 'state_space':
        a, b, c, d = (_matrix(where, k, section[k], 2) for k in ('a', 'b', 'c', 'd'))
        n = a.shape[0]
        for key, arr, shape in (('a', a, (n, n)), ('b', b, (n, 1)), ('c', c, (1, n)),
                                ('d', d, (1, 1))):
            if arr.shape != shape:
                raise ModelFileError(f'{where}.{key} must have shape {shape} (SISO with {n} '
                                     f'states), got {arr.shape}')
        sys = control.ss(a, b, c, d, ts if ts > 0 else 0)
    else:
        num = _matrix(where, 'num', section['num'], 1)
        den = _matrix(where, 'den', section['den'], 1)
        if den.size == 0 or den[0] == 0.0:
            raise ModelFileError(f'{where}.den must start with a non-zero coefficient')
        if num.size > den.size:
            raise ModelFileError(f'{where}: num has a higher degree than den (improper)')
        sys = control.tf(num, den, ts if ts > 0 else 0)
    if ts > 0.0:
        if abs(ts - dt) > 1e-9 * dt:
            raise ModelFileError(f'{where}.dt = {ts!r} s differs from the trial sample time '
                                 f'{dt!r} s')
        return sys
    disc = control.c2d(sys, dt, method='zoh')
    if kind == 'transfer_function':   # c2d of a TF can leave cancelling pole/zero pairs
        disc = control.minreal(disc, verbose=False)
    return disc


def design_model_from_mapping(doc: Any, dt: float, where: str = 'model') -> DesignModel:
    """The closed-loop DesignModel Δu → y at sample time ``dt`` [s] from a parsed file."""
    import control
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise ModelFileError(f'dt must be finite and > 0, got {dt!r}')
    if not isinstance(doc, Mapping):
        raise ModelFileError(f'{where}: top level must be a mapping with plant[, controller]')
    unknown = sorted(set(doc) - {'plant', 'controller'})
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} (known: controller, plant)')
    if 'plant' not in doc:
        raise ModelFileError(f'{where}: missing plant')
    plant = control_system(f'{where}: plant', doc['plant'], dt)
    loop = plant
    if doc.get('controller') is not None:
        ctrl = control_system(f'{where}: controller', doc['controller'], dt)
        loop = control.feedback(plant, ctrl, sign=-1)
        if isinstance(loop, control.TransferFunction):
            loop = control.minreal(loop, verbose=False)
    ss = control.ss(loop)
    a, b, c, d = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)) or not np.all(np.isfinite(c)):
        raise ModelFileError(f'{where}: the closed loop has non-finite entries')
    poles = np.linalg.eigvals(a) if a.size else np.zeros(0)
    if poles.size and np.max(np.abs(poles)) >= 1.0:
        raise ModelFileError(
            f'{where}: the closed loop is not stable (largest pole magnitude '
            f'{float(np.max(np.abs(poles))):.6g} >= 1 at dt = {dt:g} s); learning needs a stable '
            'loop: add or fix the controller')
    return DesignModel(a, b.reshape(-1), c.reshape(-1), float(d.reshape(-1)[0]), dt,
                       name=f'{where} closed loop' if 'controller' in doc else where)


def load_design_model(path: str | Path, dt: float) -> DesignModel:
    """Read the YAML model file ``path`` (module docstring) for trials at ``dt`` [s]."""
    import yaml
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ModelFileError(f'model file {p}: cannot read it: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ModelFileError(f'model file {p}: not valid YAML: {exc}') from None
    return design_model_from_mapping(doc, dt, where=f'model file {p}')
