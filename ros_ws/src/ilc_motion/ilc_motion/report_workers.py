"""The report's worker processes: reading bags and drawing one-trial figures on up to
``workers`` processes (``multiprocessing`` spawn), or in this process for small runs.
"""
from __future__ import annotations

import contextlib
import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterator, Sequence

from .report_data import ReportError, RunData, TrialResult
from .report_figures import pyplot

__all__ = ['available_cpus', 'PARALLEL_MIN_BYTES', 'Workers', 'with_trial']


def available_cpus() -> int:
    """CPUs this process may run on (its affinity), at least 1."""
    return max(1, len(os.sched_getaffinity(0)))


#: Bags holding fewer bytes than this in all are read in this process, whatever the
#: workers: starting a worker (about a second of imports) would cost more than it saves
#: (32 MB: ~8 of the default 10 s trial bags, about as long to read on one core).
PARALLEL_MIN_BYTES = 32 * 1024 * 1024


class Workers:
    """Up to ``workers`` worker processes for the report (none for ``workers`` < 2):
    bag reading is pure Python (a tenth of a second or more per 10 s trial bag)
    and each figure ~0.4 s of matplotlib. The processes start at the first use.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool: Any = None
        self._drawn: list[Any] = []

    def size_for(self, paths: Sequence[Path]) -> None:
        """No workers for bags of fewer than :data:`PARALLEL_MIN_BYTES` in all."""
        total = sum(f.stat().st_size for path in paths if path.is_dir()
                    for f in path.iterdir() if f.suffix in ('.mcap', '.db3'))
        if total < PARALLEL_MIN_BYTES:
            self.workers = 1

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None)

    def _executor(self) -> Any:
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor
            # spawn: a fresh interpreter per worker, never a fork of a caller with threads
            # (the orchestrator builds its report in-process; numpy's BLAS has threads)
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context('spawn'),
                                             initializer=_worker_ignores_sigint)
        return self._pool

    @staticmethod
    @contextlib.contextmanager
    def _died_is_report_error() -> Iterator[None]:
        """A worker that died (killed, crashed) is a ReportError of the report."""
        from concurrent.futures.process import BrokenProcessPool
        try:
            yield
        except BrokenProcessPool as exc:
            raise ReportError(f'a report worker process died ({exc}); workers=1 does the '
                              'work in this process') from exc

    def map(self, fn: Any, *iterables: Sequence[Any]) -> list[Any]:
        """[fn(*args) for args in zip(*iterables)], in order, on the workers."""
        if self.workers < 2 or len(iterables[0]) < 2:
            return [fn(*args) for args in zip(*iterables)]
        with self._died_is_report_error():
            return list(self._executor().map(fn, *iterables))

    def draw(self, figure: Any, *args: Any) -> None:
        """``figure(plt, *args)``: here without workers, else on one (:meth:`wait`)."""
        if self.workers < 2:
            figure(pyplot(), *args)
        else:
            self._drawn.append(self._executor().submit(_draw, figure, *args))

    def wait(self) -> None:
        """Wait for every figure :meth:`draw` sent; a figure's error is raised here."""
        drawn, self._drawn = self._drawn, []
        with self._died_is_report_error():
            for future in drawn:
                future.result()


def _worker_ignores_sigint() -> None:
    """A worker leaves Ctrl-C (SIGINT to the whole process group) to its parent, which
    stops the pool after the tasks running finish (< 1 s each).
    """
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _draw(figure: Any, *args: Any) -> None:
    """A worker's figure: ``figure(plt, *args)`` (a module-level function, picklable)."""
    figure(pyplot(), *args)


def with_trial(run: RunData, trial: TrialResult) -> RunData:
    """``run`` with only ``trial`` (what a figure of that trial needs, to a worker)."""
    return replace(run, trials=[trial], bad=[])
