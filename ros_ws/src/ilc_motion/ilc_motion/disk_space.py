"""Disk space of a run: what it needs before it starts, and a full disk while it runs.

One trial writes its bag (``bags/trial_<k>``: states, commands, trial data, the
feed-forward) and the learner's record of it (``learner/trial_<k>.npz``), both linear in
the samples N per joint: :func:`trial_bytes` is the one formula (its constants measured
on the paper's run, N = 10,000, one joint: a PD / ILC trial's bag 4.18 MB and record
0.72 MB; the LFFC trial's 4.59 MB and 1.12 MB). :func:`check_free_space` refuses a run
that would not fit before any node starts; :func:`is_disk_full` tells an ENOSPC
(or a quota) in an exception's chain, which the orchestrator turns into
:class:`~ilc_motion.errors.DiskFull` (exit code 5).
"""
from __future__ import annotations

import errno
import shutil
from pathlib import Path

__all__ = ['BYTES_PER_SAMPLE', 'FIXED_BYTES', 'REPORT_BYTES', 'trial_bytes', 'run_bytes',
           'free_bytes', 'check_free_space', 'is_disk_full', 'DISK_FULL_ERRNOS']

#: Bag + learner record bytes per sample and joint of one trial, an upper bound
#: (the LFFC trial's 5.71 MB / 10,000 samples, rounded up).
BYTES_PER_SAMPLE = 600
#: Per trial, beside the samples: metadata.yaml, the MCAP schemas and index [bytes].
FIXED_BYTES = 64 * 1024
#: The run's other files (params.yaml, summaries, logs) and the report's figures [bytes].
REPORT_BYTES = 8 * 1024 * 1024
#: errno values that mean "no room to write".
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


def trial_bytes(n_samples: int, n_joints: int = 1) -> int:
    """Bytes one trial of ``n_samples`` samples and ``n_joints`` joints writes (bag and
    learner record), an upper bound.
    """
    return n_samples * max(1, n_joints) * BYTES_PER_SAMPLE + FIXED_BYTES


def run_bytes(trials: int, n_samples: int, n_joints: int = 1, record: bool = True) -> int:
    """Bytes a run of ``trials`` trials needs in its folder (without recording: the
    learner's records only, bounded by the same formula).
    """
    per_trial = trial_bytes(n_samples, n_joints)
    return max(0, trials) * per_trial + (REPORT_BYTES if record else 0)


def free_bytes(folder: Path) -> tuple[Path, int]:
    """The nearest existing ancestor of ``folder`` (itself if it exists) and the bytes
    free on its file system for an unprivileged writer.
    """
    probe = Path(folder).resolve()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe, shutil.disk_usage(probe).free


def _mb(n: int) -> str:
    return f'{n / 1e6:.1f} MB'


def check_free_space(folder: Path, trials: int, n_samples: int, n_joints: int = 1,
                     record: bool = True) -> str | None:
    """None when ``folder``'s file system has room for the run, else the one line saying
    how much it needs and has.
    """
    need = run_bytes(trials, n_samples, n_joints, record)
    where, free = free_bytes(folder)
    if free >= need:
        return None
    return (f'not enough disk space for the run folder {folder}: {trials} trial(s) of '
            f'{n_samples} samples x {n_joints} joint(s) need about {_mb(need)} '
            f'({_mb(trial_bytes(n_samples, n_joints))} per trial), {where} has {_mb(free)} '
            'free; free some space, give --run-dir on another disk, or run fewer '
            '--iterations')


def is_disk_full(exc: BaseException | None) -> bool:
    """True when ``exc``, or an exception it was raised from or during, is an OSError
    saying the disk (or the quota) is full.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_ERRNOS:
            return True
        exc = exc.__cause__ or exc.__context__
    return False


#: What a run stopped mid-trial by a full disk leaves.
STOPPED_NOTE = ("the finished trials' bags are complete and readable, the unfinished "
                "trial's bag was removed; --run-dir on this folder resumes")


def disk_full_line(folder: Path, exc: BaseException | None = None,
                   note: str = STOPPED_NOTE) -> str:
    """The one line of a run stopped by a full disk: the folder, its free space, ``note``."""
    _, free = free_bytes(folder)
    what = f' ({exc.strerror})' if isinstance(exc, OSError) and exc.strerror else ''
    return f'disk full{what}: the run folder {folder} has {free} bytes free; stopped; {note}'
