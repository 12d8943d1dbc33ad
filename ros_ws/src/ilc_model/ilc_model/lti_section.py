"""One LTI section of a model file (``plant:`` or ``controller:``): a state space
(a, b, c, d), a transfer function (num, den), zeros / poles / gain, each with an optional
``dt`` [s] (0 or absent: continuous, discretised by ZOH at the trial's dt), or
``pickle: FILE`` (a python-control model); see :mod:`ilc_model.model_file`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import ModelFileError
from .model_pickle import checked_pickle, load_control_pickle

__all__ = ['control_system']

_SS_KEYS = {'a', 'b', 'c', 'd', 'dt'}
_TF_KEYS = {'num', 'den', 'dt'}
_ZPK_KEYS = {'zeros', 'poles', 'gain', 'dt'}
_PICKLE_KEYS = {'pickle'}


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


def control_system(where: str, section: Any, dt: float, base: Path | None = None) -> Any:
    """A python-control LTI system (discrete at ``dt`` [s]) from one model section
    (numbers, or ``pickle: FILE`` relative to ``base``, the YAML file's folder).
    """
    if not isinstance(section, Mapping):
        raise ModelFileError(f'{where} must be a mapping (a, b, c, d[, dt], num, den[, dt], '
                             'zeros, poles, gain[, dt] or pickle)')
    if 'pickle' in section:
        return _pickled(where, section, dt, base)
    kind = _kind(where, set(section))
    ts = _sample_time(where, section)
    if kind == 'state_space':
        sys = _state_space(where, section, ts)
    elif kind == 'zpk':
        sys = _zpk(where, section, ts)
    else:
        sys = _transfer_function(where, section, ts)
    return _discrete(where, sys, kind, ts, dt)


def _pickled(where: str, section: Mapping[str, Any], dt: float, base: Path | None) -> Any:
    """A ``pickle: FILE`` section's system (the pickled model carries its own dt)."""
    unknown = sorted(set(section) - _PICKLE_KEYS)
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} beside pickle (the pickled '
                             'model carries its own dt)')
    name = section['pickle']
    if not isinstance(name, str) or not name:
        raise ModelFileError(f'{where}.pickle must be a file name, got {name!r}')
    path = Path(name) if base is None or Path(name).is_absolute() else base / name
    sys, kind, ts = checked_pickle(where, load_control_pickle(path, where))
    return _discrete(where, sys, kind, ts, dt)


def _kind(where: str, keys: set[str]) -> str:
    """'state_space', 'transfer_function' or 'zpk' of a section's ``keys`` (all known,
    none missing).
    """
    if keys & {'a', 'b', 'c', 'd'}:
        kind, allowed = 'state_space', _SS_KEYS
    elif keys & {'num', 'den'}:
        kind, allowed = 'transfer_function', _TF_KEYS
    elif keys & {'zeros', 'poles', 'gain'}:
        kind, allowed = 'zpk', _ZPK_KEYS
    else:
        raise ModelFileError(f'{where}: give a state space (a, b, c, d), a transfer function '
                             f'(num, den) or zeros, poles, gain; keys: {sorted(keys)}')
    unknown = sorted(keys - allowed)
    if unknown:
        raise ModelFileError(f'{where}: unknown keys {unknown} for a {kind} (known: '
                             f'{sorted(allowed)})')
    missing = sorted((allowed - {'dt'}) - keys)
    if missing:
        raise ModelFileError(f'{where}: missing {missing}')
    return kind


def _state_space(where: str, section: Mapping[str, Any], ts: float) -> Any:
    """The python-control system of an a, b, c, d section (SISO)."""
    import control
    a, b, c, d = (_matrix(where, k, section[k], 2) for k in ('a', 'b', 'c', 'd'))
    n = a.shape[0]
    for key, arr, shape in (('a', a, (n, n)), ('b', b, (n, 1)), ('c', c, (1, n)),
                            ('d', d, (1, 1))):
        if arr.shape != shape:
            raise ModelFileError(f'{where}.{key} must have shape {shape} (SISO with {n} '
                                 f'states), got {arr.shape}')
    return control.ss(a, b, c, d, ts if ts > 0 else 0)


def _transfer_function(where: str, section: Mapping[str, Any], ts: float) -> Any:
    """The python-control system of a num, den section (proper)."""
    import control
    num = _matrix(where, 'num', section['num'], 1)
    den = _matrix(where, 'den', section['den'], 1)
    if den.size == 0 or den[0] == 0.0:
        raise ModelFileError(f'{where}.den must start with a non-zero coefficient')
    if num.size > den.size:
        raise ModelFileError(f'{where}: num has a higher degree than den (improper)')
    return control.tf(num, den, ts if ts > 0 else 0)


def _roots(where: str, key: str, value: Any) -> np.ndarray:
    """Roots of a zpk section: numbers or [re, im] pairs, in conjugate pairs."""
    if not isinstance(value, list):
        raise ModelFileError(f'{where}.{key} must be a list of roots (a number or [re, im] '
                             f'each), got {value!r}')
    roots = []
    for item in value:
        pair = item if isinstance(item, list) else [item, 0.0]
        if len(pair) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                     and math.isfinite(x) for x in pair):
            raise ModelFileError(f'{where}.{key}: {item!r} is not a finite number or [re, im]')
        roots.append(complex(pair[0], pair[1]))
    out = np.array(roots, dtype=complex)
    if np.max(np.abs(np.imag(np.poly(out))), initial=0.0) > 1e-9 * max(
            1.0, float(np.max(np.abs(np.poly(out)), initial=1.0))):
        raise ModelFileError(f'{where}.{key}: complex roots must come in conjugate pairs')
    return out


def _zpk(where: str, section: Mapping[str, Any], ts: float) -> Any:
    """The python-control system of a zeros / poles / gain section."""
    import control
    zeros = _roots(where, 'zeros', section['zeros'])
    poles = _roots(where, 'poles', section['poles'])
    gain = section['gain']
    if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not math.isfinite(gain):
        raise ModelFileError(f'{where}.gain must be a finite number, got {gain!r}')
    if zeros.size > poles.size:
        raise ModelFileError(f'{where}: more zeros than poles (improper)')
    num = float(gain) * np.real(np.poly(zeros)) if zeros.size else np.array([float(gain)])
    return control.tf(num, np.real(np.poly(poles)), ts if ts > 0 else 0)


def _discrete(where: str, sys: Any, kind: str, ts: float, dt: float) -> Any:
    """``sys`` at the trial sample time ``dt`` [s]: a discrete one as it is (its ``ts``
    must equal dt), a continuous one (ts = 0) by ZOH.
    """
    import control
    if ts > 0.0:
        if abs(ts - dt) > 1e-9 * dt:
            raise ModelFileError(f'{where}.dt = {ts!r} s differs from the trial sample time '
                                 f'{dt!r} s')
        return sys
    disc = control.c2d(sys, dt, method='zoh')
    if kind in ('transfer_function', 'zpk'):   # c2d of a TF can leave cancelling pairs
        disc = control.minreal(disc, verbose=False)
    return disc
