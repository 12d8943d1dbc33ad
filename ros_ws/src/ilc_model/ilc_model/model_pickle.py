"""Pickled python-control models: a restricted unpickler and a writer (pure Python).

Unpickling can run code: load only pickles you made or trust. The loader narrows the
risk without removing it: it resolves only the python-control and numpy names a model
needs (anything else, e.g. a function of ``os`` or a dill pickle, is refused before it
is called) and refuses an object that is not a StateSpace or a TransferFunction.
python-control 0.10.2 cannot pickle a StateSpace with the standard ``pickle`` (its
``__init__`` keeps lambdas, python-control issue #1162): ``save_control_model`` writes
one that is rebuilt as ``control.ss(A, B, C, D, dt)`` on load.
"""

from __future__ import annotations

import io
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ModelFileError

__all__ = ['PICKLE_SUFFIXES', 'load_control_pickle', 'save_control_model', 'checked_pickle']

#: File name endings read as a pickled python-control model.
PICKLE_SUFFIXES = ('.pkl', '.pickle')
#: The only globals a model pickle may name (module, name): python-control's two LTI
#: classes and their constructors, and what numpy needs to rebuild an array.
_PICKLE_GLOBALS = frozenset({
    ('control.statesp', 'StateSpace'), ('control.statesp', 'ss'),
    ('control.xferfcn', 'TransferFunction'), ('control.xferfcn', 'tf'),
    ('numpy', 'ndarray'), ('numpy', 'dtype'),
    ('numpy._core.multiarray', '_reconstruct'), ('numpy.core.multiarray', '_reconstruct'),
    ('numpy._core.multiarray', 'scalar'), ('numpy.core.multiarray', 'scalar'),
})


class _RefusedGlobal(pickle.UnpicklingError):
    """A model pickle names something outside ``_PICKLE_GLOBALS``."""


class _ModelUnpickler(pickle.Unpickler):
    """Resolves only the names in ``_PICKLE_GLOBALS`` (pickle docs: restricting globals)."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in _PICKLE_GLOBALS:
            raise _RefusedGlobal(
                f'it names {module}.{name}, which a python-control model does not need '
                '(only control.StateSpace / TransferFunction and numpy arrays are read)')
        return super().find_class(module, name)


def load_control_pickle(path: str | Path, where: str | None = None) -> Any:
    """The ``control.StateSpace`` / ``control.TransferFunction`` pickled in ``path``.

    Raises ModelFileError: unreadable, not a pickle, a pickle naming anything but
    python-control's LTI classes and numpy arrays, or an object of another type.
    Unpickling can run code: load only files you trust (module docstring).
    """
    import control
    p = Path(path)
    where = where or f'model file {p}'
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ModelFileError(f'{where}: cannot read the pickle {p}: {exc.strerror}') from None
    try:
        obj = _ModelUnpickler(io.BytesIO(raw)).load()
    except _RefusedGlobal as exc:
        raise ModelFileError(f'{where}: refused the pickle {p}: {exc}') from None
    except Exception as exc:  # noqa: BLE001 - a corrupt pickle raises anything
        raise ModelFileError(f'{where}: {p} is not a readable pickle: {exc!r}') from None
    if not isinstance(obj, (control.StateSpace, control.TransferFunction)):
        raise ModelFileError(f'{where}: the pickle {p} holds a {type(obj).__module__}.'
                             f'{type(obj).__qualname__}, not a control.StateSpace or '
                             'control.TransferFunction')
    return obj


def save_control_model(system: Any, path: str | Path) -> Path:
    """Pickle a SISO ``control.StateSpace`` / ``control.TransferFunction`` to ``path``
    so that ``load_control_pickle`` reads it back (a StateSpace as
    ``control.ss(A, B, C, D, dt)``: python-control 0.10.2 cannot pickle one itself).
    """
    import copyreg
    import control
    if not isinstance(system, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f'need a control.StateSpace or control.TransferFunction, got '
                        f'{type(system).__name__}')
    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=4)
    pickler.dispatch_table = copyreg.dispatch_table.copy()
    pickler.dispatch_table[control.StateSpace] = lambda s: (
        control.ss, (np.asarray(s.A), np.asarray(s.B), np.asarray(s.C), np.asarray(s.D), s.dt))
    pickler.dump(system)
    out = Path(path)
    out.write_bytes(buf.getvalue())
    return out


def checked_pickle(where: str, sys: Any) -> tuple[Any, str, float]:
    """(system, kind, sample time [s]; 0 = continuous) of a loaded pickle: SISO, finite,
    with a definite time base.
    """
    import control
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ModelFileError(f'{where}: the model must be SISO, it has {sys.ninputs} '
                             f'input(s) and {sys.noutputs} output(s)')
    if isinstance(sys, control.StateSpace):
        arrays: tuple[Any, ...] = (sys.A, sys.B, sys.C, sys.D)
        kind = 'state_space'
        static = sys.nstates == 0
    else:
        num, den = (np.trim_zeros(np.atleast_1d(np.asarray(x[0][0], dtype=float)), 'f')
                    for x in control.tfdata(sys))
        arrays, kind = (num, den), 'transfer_function'
        if num.size > den.size:
            raise ModelFileError(f'{where}: num has a higher degree than den (improper)')
        static = den.size == 1
    if not all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in arrays):
        raise ModelFileError(f'{where}: the model has non-finite entries')
    ts = sys.dt
    if ts is None and static:
        ts = 0   # a static gain (python-control gives it dt None): the same in any time base
    if ts is None or isinstance(ts, bool):
        raise ModelFileError(f'{where}: the model has an unspecified sample time (dt = {ts!r}); '
                             'give dt = 0 (continuous) or the sample time [s]')
    if not (isinstance(ts, (int, float, np.floating)) and math.isfinite(ts) and ts >= 0):
        raise ModelFileError(f'{where}: dt must be a number >= 0 [s], got {ts!r}')
    return sys, kind, float(ts)
