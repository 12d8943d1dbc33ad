"""Persistent store of learned trials, so a restarted learner resumes (pure numpy).

One file per trial, ``<directory>/trial_0007.npz``, holding the trial's signals
(the trial_data keys, arrays as given: ``t`` (N,), the others (n_joints, N)),
``next_delta_u`` (Δu_{k+1} [A] computed from it, (n_joints, N)), ``trial``
(k) and ``phase`` (the trial data's PHASE_* value: an EXCITATION trial of the
model-free law is stored like the others and told apart by it; a store written
before it has no ``phase``). A store written by the one-joint learner before several
joints holds 1-D arrays; the learner reads them as one joint. Files are written to a temporary file
in the same directory, flushed and fsync'ed, then renamed with ``os.replace`` (atomic
on POSIX), so a reader never sees a half-written trial; leftover temporary files are
ignored.

``<directory>/unfreeze_requests.json`` (``{"before_trial": [5, 9]}``, written the same
way) lists the trial index each granted request to unfreeze the divergence guard
came before, so a resumed learner replays them (:mod:`ilc_controller.divergence`).
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import warnings
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping

import numpy as np

__all__ = ['TrialStore']

_NAME = re.compile(r'^trial_(\d{4,})\.npz$')
_RESERVED = ('next_delta_u', 'trial', 'phase')
#: File name of the recorded unfreeze requests in the store directory.
UNFREEZE_REQUESTS = 'unfreeze_requests.json'


class TrialStore:
    """Directory of ``trial_<k:04d>.npz`` files (created if missing)."""

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)

    def path(self, k: int) -> Path:
        """File of trial k."""
        return self.directory / f'trial_{self._index(k):04d}.npz'

    @staticmethod
    def _index(k: int) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f'trial index must be an integer >= 0, got {k!r}')
        return int(k)

    def save(self, k: int, trial: Mapping[str, np.ndarray], next_delta_u: np.ndarray,
             phase: int | None = None) -> Path:
        """Store trial k, Δu_{k+1} [A] and the trial's phase (PHASE_*, None = not
        stored) atomically; returns the file path.
        """
        k = self._index(k)
        arrays: dict[str, Any] = {}   # Any: numpy's savez stub types **kwds like allow_pickle
        for key, value in trial.items():
            if key in _RESERVED:
                raise ValueError(f'trial signal name {key!r} is reserved by the store')
            arrays[str(key)] = np.asarray(value)
        arrays['next_delta_u'] = np.asarray(next_delta_u, dtype=float)
        arrays['trial'] = np.asarray(k, dtype=np.int64)
        if phase is not None:
            arrays['phase'] = np.asarray(int(phase), dtype=np.int64)
        return self._write_atomic(self.path(k), lambda fh: np.savez(fh, **arrays))

    def _write_atomic(self, final: Path, write: Callable[[BinaryIO], object]) -> Path:
        """``write(file)`` to a temporary file beside ``final``, fsync, rename onto it."""
        fd, tmp = tempfile.mkstemp(prefix=f'.{final.stem}.', suffix='.tmp', dir=self.directory)
        try:
            with os.fdopen(fd, 'wb') as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise
        self._fsync_dir()
        return final

    def _fsync_dir(self) -> None:
        try:
            dfd = os.open(self.directory, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(dfd)
        except OSError:
            pass
        finally:
            os.close(dfd)

    def indices(self) -> list[int]:
        """Stored trial indices, ascending (scans the directory)."""
        out = []
        for entry in os.scandir(self.directory):
            m = _NAME.match(entry.name)
            if m and entry.is_file():
                out.append(int(m.group(1)))
        return sorted(out)

    def has(self, k: int) -> bool:
        """True if trial k is stored."""
        return self.path(k).is_file()

    def load(self, k: int) -> dict[str, np.ndarray]:
        """Trial k's signals plus 'next_delta_u' [A], 'trial' (int) and, if stored,
        'phase' (int).

        Raises FileNotFoundError if trial k is not stored, ValueError if the file
        is unreadable.
        """
        path = self.path(k)
        try:
            with np.load(path, allow_pickle=False) as data:
                out = {key: data[key] for key in data.files}
        except FileNotFoundError:
            raise
        except Exception as exc:  # zipfile.BadZipFile, OSError, EOFError, ...
            raise ValueError(f'{path}: unreadable trial file: {exc}') from exc
        if 'next_delta_u' not in out or 'trial' not in out:
            raise ValueError(f'{path}: not a trial file (no next_delta_u / trial)')
        out['trial'] = int(out['trial'])
        if 'phase' in out:
            out['phase'] = int(out['phase'])
        return out

    def latest(self) -> tuple[int, np.ndarray] | None:
        """(k, Δu_{k+1}) of the highest stored trial, or None if none is stored.
        An unreadable file is skipped (with a warning) in favour of the one before.
        """
        for k in reversed(self.indices()):
            try:
                data = self.load(k)
            except (ValueError, FileNotFoundError) as exc:
                warnings.warn(f'skipping trial {k}: {exc}', RuntimeWarning, stacklevel=2)
                continue
            return k, np.asarray(data['next_delta_u'], dtype=float)
        return None

    @property
    def unfreeze_requests_path(self) -> Path:
        """File of the recorded unfreeze requests."""
        return self.directory / UNFREEZE_REQUESTS

    def unfreeze_requests(self) -> list[int]:
        """Trial indices the recorded unfreeze requests came before ([] if none).

        Raises ValueError if the file is unreadable or malformed.
        """
        path = self.unfreeze_requests_path
        try:
            doc = json.loads(path.read_text())
        except FileNotFoundError:
            return []
        except (OSError, ValueError) as exc:
            raise ValueError(f'{path}: unreadable: {exc}') from exc
        before = doc.get('before_trial') if isinstance(doc, dict) else None
        if not isinstance(before, list) or not all(
                isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in before):
            raise ValueError(f'{path}: expected {{"before_trial": [<trial index>, ...]}}')
        return before

    def record_unfreeze_request(self, before_trial: int) -> Path:
        """Append a request made before trial ``before_trial`` (atomic rewrite)."""
        before = self.unfreeze_requests() + [self._index(before_trial)]
        data = json.dumps({'before_trial': before}).encode()
        return self._write_atomic(self.unfreeze_requests_path, lambda fh: fh.write(data))

    def clear_unfreeze_requests(self) -> None:
        """Forget the recorded requests (a run that starts again at trial 0)."""
        self.unfreeze_requests_path.unlink(missing_ok=True)
        self._fsync_dir()
