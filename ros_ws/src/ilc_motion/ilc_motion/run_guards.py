"""The run folder's disk and a resumed run (:class:`RunGuards`, a collaborator of
:class:`ilc_motion.orchestrator.Orchestrator`). Before any node starts, a run whose
folder cannot hold its trials (:mod:`.disk_space`) or that ends before the trials its
folder already holds is refused; while it runs, a full disk stops it
(:class:`~ilc_motion.errors.DiskFull`) with every finished trial's bag complete and the
unfinished one removed; a resumed run keeps the summary rows of its earlier trials.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Callable

from .disk_space import check_free_space, disk_full_line, free_bytes, is_disk_full, trial_bytes
from .errors import DiskFull, NodeDied, SettingsRefused
from .run_folder import RunFolder, TrialResult


class RunGuards:
    """The disk and resume checks of one run.

    Args:
        folder: the run folder (its ``run_dir``; bags are set aside through it).
        config: the experiment (``iterations``, ``record``, ``nodes``).
        console: rich Console for the lines said.
    """

    def __init__(self, folder: RunFolder, config: Any, console: Any) -> None:
        self.folder = folder
        self.run_dir: Path = folder.run_dir
        self.config = config
        self.console = console

    def stored_trials(self) -> list[int]:
        """Trials the run folder's learner store holds (a run to resume), ascending."""
        from ilc_controller.trial_store import TrialStore
        store = self.run_dir / 'learner'
        return TrialStore(store).indices() if store.is_dir() else []

    def check_resume_first(self) -> None:
        """A run folder that holds trials 0..j (its learner's store) resumes at j + 1:
        SettingsRefused when the experiment ends before that (nothing left to run).
        """
        stored = self.stored_trials()
        if not stored or self.config.nodes.get('ilc_learner', {}).get('resume') is False:
            return
        j = stored[-1]
        if j + 1 > self.config.iterations:
            raise SettingsRefused([
                f'{self.run_dir} holds trials 0..{j} already (learner/): iterations = '
                f'{self.config.iterations} asks for trials 0..{self.config.iterations}, '
                f'nothing is left to run (give --iterations {j + 1} or more to continue it, '
                'or a new --run-dir)'])
        self.console.print(f'resuming {self.run_dir}: trials 0..{j} stored, trials '
                           f'{j + 1}..{self.config.iterations} to run')

    def earlier_rows(self, first: int) -> list[TrialResult] | None:
        """The rows a resumed run (``first`` > 0) keeps: summary.json's trials before
        ``first`` (the folder's earlier runs), so its summary covers trials 0 ...;
        None when there is nothing to keep.
        """
        path = self.run_dir / 'summary.json'
        if not first or not path.is_file():
            return None
        try:
            rows = json.loads(path.read_text()).get('trials', [])
            return [TrialResult(**row) for row in rows if row['k'] < first]
        except (ValueError, TypeError, KeyError) as exc:
            self.console.print(f'[yellow]the earlier trials of {path} are not kept: {exc}[/]')
            return None

    def check_disk_first(self) -> None:
        """Refuse a run whose folder's disk cannot hold its trials (DiskFull, before
        any node starts): :func:`ilc_motion.disk_space.check_free_space` for the trials
        not yet in the folder (a resumed run has some), N and the joints of its reference.
        """
        from .settings_gate import run_reference
        ref = run_reference(self.config)
        bags = self.run_dir / 'bags'
        done = len(list(bags.glob('trial_[0-9][0-9][0-9][0-9]'))) if bags.is_dir() \
            else 0
        line = check_free_space(self.run_dir, self.config.iterations + 1 - done, ref.n,
                                ref.n_joints, self.config.record)
        if line is not None:
            raise DiskFull(line)

    def check_room(self, k: int, reference: Any) -> None:
        """DiskFull before trial k starts when its folder has no room for one trial of
        ``reference`` (its ``n`` and ``n_joints``; None: not known yet, no check).
        """
        if reference is None:
            return
        need = trial_bytes(reference.n, reference.n_joints)
        _, free = free_bytes(self.run_dir)
        if free < need:
            line = (f'disk full: the run folder {self.run_dir} has {free / 1e6:.1f} MB free, '
                    f'trial {k} needs about {need / 1e6:.1f} MB; stopped before it (the '
                    'finished trials are complete; --run-dir on this folder resumes)')
            raise DiskFull(line)

    def died_of_full_disk(self, died: NodeDied) -> None:
        """DiskFull when ``died`` says its disk is full (a restart would fail again)."""
        if 'No space left on device' in died.log_tail or 'ENOSPC' in died.log_tail:
            line = disk_full_line(self.run_dir) + f' (node {died.name} exited: no space left)'
            raise DiskFull(line) from died

    @staticmethod
    def write_if_room(write: Callable[[], None]) -> None:
        """``write()`` (the summary), which a full disk does not stop (the last complete
        summary stays: it is written whole or not at all).
        """
        try:
            write()
        except OSError as exc:
            if not is_disk_full(exc):
                raise

    @staticmethod
    def disk_ok(recorder: Any) -> bool:
        """True, or raise the recorder's write failure when it is a full disk."""
        failure = getattr(recorder, 'write_failure', None)
        if failure is not None and is_disk_full(failure):
            raise failure
        return True

    @staticmethod
    def start_trial_bag(recorder: Any, bag_path: Path, k: int, min_attempt: int) -> None:
        """Open trial k's bag in ``recorder`` for attempts >= ``min_attempt`` (the one the
        next trial/start begins: samples of an earlier attempt are kept out); one a full
        disk left half-created is removed.
        """
        try:
            recorder.start_bag(bag_path, trial=k, min_attempt=min_attempt)
        except OSError as exc:
            if is_disk_full(exc):
                shutil.rmtree(bag_path, ignore_errors=True)
            raise

    def close_trial_bag(self, recorder: Any, bag_path: Path, aborted: bool) -> Any:
        """Close ``recorder``'s bag; set it aside when the trial was ``aborted``. A bag
        whose writes or close failed for a full disk is removed (it cannot be read), and
        the failure raised once the bag is gone. Returns the bag's summary.
        """
        failure: BaseException | None = None
        try:
            summary = recorder.close_bag()
        except OSError as exc:
            summary, failure = None, exc
        failure = failure or getattr(recorder, 'write_failure', None)
        if failure is not None and is_disk_full(failure):
            shutil.rmtree(bag_path, ignore_errors=True)   # disk_full_line says so
            raise failure
        if failure is not None:
            raise failure
        if aborted:
            self.folder.set_aside(bag_path)
        return summary

    def probe_timing(self, domain_id: int,
                     effective_params: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
        """Wall clock with the PD over DDS: time the state -> command hop at the run's dt
        before any trial (:mod:`.timing_probe`) and say whether this machine sustains it,
        and what works instead when it does not (the run goes on).
        """
        from .timing_probe import probe_lines, probe_round_trips
        dt = float(effective_params['slider_sim']['dt_s'])
        limit = float(effective_params['ilc_learner']['max_command_miss_fraction'])
        try:
            timing, serial_p99 = probe_round_trips(domain_id, dt)
        except RuntimeError as exc:
            self.console.print(f'[yellow]timing probe not run: {exc}[/]')
            return None
        lines, sustained = probe_lines(timing, dt, limit, serial_p99)
        probe = {'dt_s': dt, 'sustained': sustained, 'round_trip_p99_s': serial_p99,
                 **timing.__dict__}
        from rich.markup import escape
        for line in lines:
            self.console.print(escape(line), style=None if sustained else 'yellow',
                               soft_wrap=True)
        return probe
