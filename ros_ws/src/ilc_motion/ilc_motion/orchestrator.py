"""Run an ILC experiment: start the graph, run trials in lockstep, record, report.

:class:`Orchestrator` leases a ROS domain, starts every node as its own process
(the node's parameter specs + the experiment's overrides), waits until the graph is
ready (reference latched and received, feed-forward of the first trial received,
plant and controller subscriptions matched), then runs trial 0 (PD only) and ILC
iterations 1, 2, ... following the lockstep protocol of docs/ARCHITECTURE.md:

for every trial k (:class:`.trial_run.TrialRunner`): start the bag ``bags/trial_<k>``,
publish ``trial/start`` k, wait for ``ilc/trial_data`` k and ``ilc/feedforward`` k + 1,
wait until the bag holds N + 1 states and N commands, close the bag, compute max|e|,
RMS and ε = Σ|r − y| and print a progress line.

The jobs around it live in their own modules, each a collaborator built with what it
needs: the experiment (:mod:`.experiment`, :mod:`.graph_table`), the control node and
the recorder (:mod:`.control`, started and stopped by :mod:`.graph_start`), faults,
restarts and reruns (:class:`.supervision.Supervisor`, while the graph runs; the record
of them: :mod:`.fault_record`), what the run writes to its folder
(:class:`.run_folder.RunFolder`), its disk and a resumed run
(:class:`.run_guards.RunGuards`), the bag-completeness policy (:mod:`.bag_policy`), the
law-settings check before anything starts (:mod:`.settings_gate`), the design check
(:mod:`.design_check`) and the console (:mod:`.console`).

Trust: the run folder holds ``graph.key`` (mode 0600); every node gets its path
(``graph_key_file``) and refuses steering messages without its tag
(:mod:`ilc_motion_common.graph_auth`). The orchestrator itself only counts trial data
and feed-forwards that carry the tag, and checks that the feed-forward each ILC
trial applied is the learner's Δu_k; a trial that applied another one is an event
(``foreign_feedforward_applied``) and makes the run exit non-zero.
"""
from __future__ import annotations

import time
from datetime import datetime
from pathlib import Path
from typing import Any

from .console import print_progress, print_progress_header
from .control import _Control, foreign_feedforward
from .design_check import check_design
from .disk_space import disk_full_line, is_disk_full
from .errors import DesignRefused, DiskFull, ExperimentError, NodeDied, Rerun, SettingsRefused
from .experiment import (ExperimentConfig, check_shared_parameters,  # noqa: F401
                         config_with_overrides, load_node_defaults, merge_node_overrides,
                         node_specs, plan_excitation, resolve_shared, trial_phase)
from .launcher import DomainLease, LaunchError, NodeProcess, NodeSpec
from .reference_start import check_reference_start
from .phase_timings import PHASE_TIMINGS_KEY
from .reference_start import start_summary
from .run_folder import DEFAULT_RUNS_DIR, RunFolder, TrialResult
from .run_guards import RunGuards
from .settings_gate import check_settings_first
from .fault_record import FaultRecord, SignalDeferral
from .graph_start import start_ros, stop_graph
from .graph_table import GRAPH, NODE_NAMES, SHARED_PARAMETERS  # noqa: F401
from .supervision import EventHook, SupervisedGraph, Supervisor
from .trial_run import TrialRunner

__all__ = ['Orchestrator', 'ExperimentConfig', 'ExperimentError', 'DesignRefused',
           'SettingsRefused', 'NodeDied',
           'TrialResult', 'GRAPH', 'NODE_NAMES', 'SHARED_PARAMETERS', 'check_shared_parameters',
           'config_with_overrides', 'merge_node_overrides', 'resolve_shared',
           'load_node_defaults']


class Orchestrator:
    """Runs one experiment; use :meth:`run` (it cleans up in ``finally``).

    Args:
        config: the experiment.
        run_dir: the run folder (created; default ``runs/<YYYYmmdd-HHMMSS>_<name>``).
        domain_id: ROS_DOMAIN_ID to lease (default: any free one in 1..101).
        console: rich Console for progress (default: a new one).
        executor_kind: ``'events'`` or ``'single'`` for the recorder/control executor.
        on_event: optional hook ``on_event(event, k, orchestrator)`` called in the
            orchestrator's thread (see :data:`EventHook`); tests inject faults with it.
    """

    def __init__(self, config: ExperimentConfig, run_dir: Path | None = None,
                 domain_id: int | None = None, console: Any = None,
                 executor_kind: str = 'events', on_event: EventHook | None = None) -> None:
        from rich.console import Console
        config.validate()
        self.config = config
        stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
        self.run_dir = Path(run_dir) if run_dir is not None else \
            DEFAULT_RUNS_DIR / f'{stamp}_{config.name}'
        self.console = console if console is not None else Console()
        self.domain_id_request = domain_id
        self.executor_kind = executor_kind
        self.results: list[TrialResult] = []
        self.n_samples: int | None = None   # N of the reference
        self.incomplete_bags: list[str] = []  # one message per bag that lost samples
        self.dt_s: float | None = None      # sample time [s]
        self.processes: dict[str, NodeProcess] = {}
        self.specs: dict[str, NodeSpec] = {}
        self.effective_params: dict[str, dict[str, Any]] = {}
        self.on_event = on_event
        self.faults = FaultRecord(self.console)  # faults and what was done about them
        self.signals = SignalDeferral()
        self._supervisor: Supervisor | None = None  # while the graph runs
        self._trials: TrialRunner | None = None      # while the graph runs
        self.foreign_feedforward_trials: list[int] = []  # applied Δu was not the learner's
        self._key: Any = None                    # the run's GraphKey
        self._context: Any = None
        self._spinner: Any = None
        self._recorder: Any = None
        self._control: _Control | None = None
        self._lease: DomainLease | None = None
        self._launch_specs: list[NodeSpec] = []
        self.reference_start: dict[str, Any] | None = None  # r(0) vs the plant's start
        self.start_errors: dict[int, dict[str, Any]] = {}   # per trial: start vs rest
        self.phase_s: dict[str, float] = {}  # 'start' (processes -> graph ready), 'trials' [s]
        self.timing_probe: dict[str, Any] | None = None  # wall clock over DDS: the probe
        self.folder = RunFolder(self.run_dir, config)   # what the run writes to its folder
        self.guards = RunGuards(self.folder, config, self.console)  # disk and resume
        self._design_plot: Any = None  # convergence.png of the design check, written at the end
        self._header_printed = False

    events = property(lambda self: self.faults.events, doc='FaultRecord.events')
    restarts = property(lambda self: self.faults.restarts, doc='FaultRecord.restarts')
    trial_reruns = property(lambda self: self.faults.trial_reruns,
                            doc='FaultRecord.trial_reruns')
    aborted_bags = property(lambda self: self.folder.aborted_bags,
                            doc='bags set aside (their trial ran again), from run_dir')
    pending_interrupt = property(lambda self: self.signals.pending,
                                 doc='a signal deferred by a critical section')

    def interrupt(self, signum: int) -> None:
        """Body of a SIGINT/SIGTERM handler (:meth:`SignalDeferral.interrupt`)."""
        self.signals.interrupt(signum)

    @property
    def supervisor(self) -> Supervisor:
        """The fault handling of the running graph (after the graph started)."""
        assert self._supervisor is not None, 'the graph has not started'
        return self._supervisor

    def _hook(self, event: str, k: int) -> None:
        if self.on_event is not None:
            self.on_event(event, k, self)

    def _rewind(self, k: int) -> int:
        """Forget the results of trials >= k (their bags are set aside); returns k."""
        for res in [r for r in self.results if r.k >= k]:
            self.folder.set_aside(self.run_dir / 'bags' / f'trial_{res.k:04d}')
        self.results = [r for r in self.results if r.k < k]
        return k

    @property
    def recorder(self) -> Any:
        """The BagRecorder node while the experiment runs (None without recording)."""
        return self._recorder

    def run(self) -> list[TrialResult]:
        """Run the experiment. Raises ExperimentError (or KeyboardInterrupt); every node
        is stopped and every bag closed in any case.
        """
        # law settings that cannot work (Nyquist, the model-free bound, ...): refused
        # before the run folder and any node process exist
        check_settings_first(self.config, self.console)
        self.guards.check_resume_first()  # a resumed run must have trials left
        self.guards.check_disk_first()   # DiskFull before the run folder and any node exist
        try:
            first, t_ready = self._start()
            self._trial_loop(first)
            self.phase_s['trials'] = time.monotonic() - t_ready
            return self.results
        except LaunchError as exc:
            raise ExperimentError(str(exc)) from exc
        except (OSError, ExperimentError) as exc:
            if is_disk_full(exc) and not isinstance(exc, DiskFull):  # the one line to print
                raise DiskFull(disk_full_line(self.run_dir, exc)) from exc
            raise
        finally:
            self.signals.critical += 1  # a signal now is only noted (pending_interrupt)
            try:
                self.shutdown()
                if self.results or self.events:
                    RunGuards.write_if_room(self._write_summary)
                if self._design_plot is not None:
                    self._design_plot()
            finally:
                self.signals.critical -= 1

    def _start(self) -> tuple[int, float]:
        """Run folder, timing probe, node processes, design check, graph ready; returns
        the first trial (0, or where a resumed learner goes on) and when the graph was
        ready (time.monotonic() [s]).
        """
        domain_id = self._open_run_folder()  # folder, domain, graph key, params.yaml
        if self._wall_clock and not self.config.composed:  # before any node: a quiet machine
            self.timing_probe = self.guards.probe_timing(domain_id, self.effective_params)
        t_start = time.monotonic()
        self._start_graph(domain_id)  # node processes, control node, recorder
        # While the node processes start: refuse a flagged ILC design (the nodes are
        # stopped in ``finally``; no trial has run).
        learner = self.effective_params.get('ilc_learner', {})
        self._design_plot = check_design(self.config, self.run_dir, self.console,
                                         learning=bool(learner.get('enabled', True)))
        first = self.supervisor.wait_ready()  # the first trial: 0, or where a learner resumed
        rows = self.guards.earlier_rows(first)
        if rows is not None:
            self.results = rows
        t_ready = time.monotonic()
        self.phase_s['start'] = t_ready - t_start
        self._reference_ready(first, self.phase_s['start'])
        return first, t_ready

    def _trial_loop(self, first: int) -> None:
        """Trials ``first`` .. iterations (a resumed run ends there too), each run again
        after a fault, until the last or the tolerance.
        """
        cfg = self.config
        k = first
        while k <= cfg.iterations:
            res, k = self._attempt(k)
            if res is None:
                continue   # k: the trial to run (again)
            self._record(res)
            if cfg.tolerance_m > 0 and res.max_abs_error_m <= cfg.tolerance_m:
                self.console.print(f'[green]max|e| {res.max_abs_error_m:.3e} m <= tolerance '
                                   f'{cfg.tolerance_m:.3e} m after trial {k}[/]')
                break
            k += 1

    def _attempt(self, k: int) -> tuple[TrialResult | None, int]:
        """Run trial k once: (its result, k), or (None, the trial to run next) after a
        node died (restarted) or the trial is to run again.
        """
        try:
            self.supervisor.check_nodes()  # a node that died between trials
            control = self._control
            self.guards.check_room(k, None if control is None else control.reference)
            return self._run_trial(k), k
        except NodeDied as died:  # the plant or the controller died in trial k
            self.guards.died_of_full_disk(died)
            self.faults.current_trial = k
            resumed = self.supervisor.recover(died, k)  # <= k
            return None, (self._rewind(resumed) if resumed < k else k)
        except Rerun as rerun:
            self.faults.note('trial_rerun', None, rerun.reason)
            return None, self._rewind(rerun.k)

    def _record(self, res: TrialResult) -> None:
        """Keep trial ``res.k``'s result, write the summary, print its progress line."""
        with self.signals.uninterruptible():
            self.results.append(res)
            self._write_summary()
        if not self._header_printed:
            print_progress_header(self.console)
            self._header_printed = True
        print_progress(self.console, res)
        self._hook('trial_done', res.k)

    def _write_summary(self) -> None:
        """summary.csv / summary.json (:meth:`RunFolder.write_summary`)."""
        record: dict[str, Any] = {
            'events': self.events, 'restarts': self.restarts,
            'aborted_bags': self.aborted_bags, 'trial_reruns': self.trial_reruns,
            'foreign_feedforward_trials': self.foreign_feedforward_trials,
            PHASE_TIMINGS_KEY: dict(self.phase_s)}
        if self.timing_probe is not None:
            record['timing_probe'] = self.timing_probe
        record.update(start_summary(self.reference_start, self.start_errors, self.results))
        self.folder.write_summary(self.results, self.n_samples, self.dt_s, record)

    def _write_processes(self) -> None:
        """processes.json (:meth:`RunFolder.write_processes`)."""
        self.folder.write_processes(self.processes, self._lease.domain_id if self._lease
                                    else None, self.restarts)

    @property
    def _wall_clock(self) -> bool:
        """slider_sim runs ``clock_mode: wall_clock`` (--set or the experiment file)."""
        return self.config.nodes.get('slider_sim', {}).get('clock_mode') == 'wall_clock'

    # -- one trial ------------------------------------------------------------------------
    def _run_trial(self, k: int) -> TrialResult:
        """Run trial k (:class:`.trial_run.TrialRunner`), keep its start error and a lost
        sample's message.
        """
        assert self._trials is not None, 'the graph has not started'
        self.faults.current_trial = k
        usual = self.results[-1].trial_wall_s if self.results else 0.0
        outcome = self._trials.run(k, usual)
        self.start_errors[k] = outcome.start_error
        if outcome.lost is not None:
            self.incomplete_bags.append(outcome.lost)
        return outcome.result

    def _check_applied_feedforward(self, k: int) -> None:
        """A trial that applied a feed-forward other than the learner's Δu_k
        (:func:`.control.foreign_feedforward`) is an event, and the run ends non-zero.
        """
        assert self._control is not None
        why = foreign_feedforward(self._control, k, self.effective_params.get(
            'ilc_learner', {}).get('storage_dir', ''))
        if why is not None:
            self.foreign_feedforward_trials.append(k)
            self.faults.note('foreign_feedforward_applied', 'pd_controller', why)

    # -- set-up and tear-down ---------------------------------------------------------------
    def _open_run_folder(self) -> int:
        """Create the run folder, lease a domain, write the graph key and params.yaml;
        returns the ROS_DOMAIN_ID.
        """
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / 'logs').mkdir(exist_ok=True)
        self._join_partition()
        self._lease = DomainLease(self.domain_id_request)
        from ilc_motion_common.graph_auth import create_key_file
        key_file = self.run_dir / 'graph.key'
        self._key = create_key_file(key_file)
        self._launch_specs, self.effective_params = node_specs(self.config, self.run_dir,
                                                               key_file)
        from .design_model import provide_design_model  # the learner's default design model
        provide_design_model(self.run_dir, self._launch_specs, self.effective_params)
        self.folder.write_params(self.effective_params, self._lease.domain_id)
        self.console.print(f'run folder [bold]{self.run_dir}[/] '
                           f'(ROS_DOMAIN_ID {self._lease.domain_id})')
        return self._lease.domain_id

    def _join_partition(self) -> None:
        """This process and its node processes into the experiment's DDS partition."""
        from .dds_partition import PROFILE_ENV, join_partition
        profile = join_partition(self.config.dds_partition, self.run_dir)
        if profile is not None:
            self.console.print(f'DDS partition [bold]{self.config.dds_partition}[/]: a tool '
                               f'sees the data with {PROFILE_ENV}={profile}')

    def _start_graph(self, domain_id: int) -> None:
        """Start every node process, then the control node and the recorder."""
        with self.signals.uninterruptible():
            for spec in self._launch_specs:
                self.specs[spec.name] = spec
                self.processes[spec.name] = NodeProcess(spec, domain_id,
                                                        self.run_dir / 'logs').start()
            self._write_processes()
            self._start_ros(domain_id)

    def _reference_ready(self, first: int, start_s: float) -> None:
        """Take N and dt from the reference, check its start against the plant's;
        ``start_s``: node processes started -> graph ready [s].
        """
        assert self._control is not None and self._control.reference is not None
        ref = self._control.reference
        self.n_samples, self.dt_s = ref.n, ref.dt
        self.reference_start = check_reference_start(
            ref, self.effective_params.get('slider_sim', {}), self.console)
        self.console.print(f'graph ready {start_s:.1f} s after the node processes started: '
                           f'N = {ref.n} samples, '
                           f'dt = {ref.dt * 1e3:g} ms, first trial {first}'
                           + (' (resumed)' if first else ''))

    def _start_ros(self, domain_id: int) -> None:
        """The orchestrator's ROS side (:func:`.graph_start.start_ros`), then the
        :class:`Supervisor` of the running graph.
        """
        cfg = self.config
        excitation = plan_excitation(self.effective_params)
        self._context, self._control, self._recorder, self._spinner = start_ros(
            domain_id, cfg, self._key, self.executor_kind,
            lambda k: trial_phase(k, cfg.lffc_trials, cfg.pd_only, excitation),
            self.effective_params['trajectory_server']['joint_names'])
        graph = SupervisedGraph(self.processes, self.specs, self._control, self._recorder,
                                self._spinner, domain_id)
        self._supervisor = Supervisor(
            cfg, self.run_dir, graph, self.faults, self.signals,
            self.effective_params.get('ilc_learner', {}), self._wall_clock,
            write_processes=self._write_processes, on_event=self._hook)
        self._trials = TrialRunner(cfg, self.run_dir, self.console, self._control,
                                   self._recorder, self._supervisor, self.guards,
                                   self.signals, self._hook, self._wall_clock,
                                   self._check_applied_feedforward,
                                   self.effective_params.get('pd_controller', {}))

    def shutdown(self) -> None:
        """Close the bag, stop every node (SIGINT first), tear ROS down, release the domain."""
        if self._recorder is not None:
            open_bag = self._recorder.open_bag_path
            try:
                if open_bag is not None:  # interrupted mid-trial
                    self.guards.close_trial_bag(self._recorder, open_bag, aborted=True)
            except Exception as exc:  # never mask the original error
                self.console.print(f'[red]closing the bag failed: {exc!r}[/]')
        stop_graph(self.processes, self._spinner, [self._recorder, self._control and
                                                   self._control.node], self._context)
        self._spinner = self._recorder = self._control = self._context = None
        self._supervisor = self._trials = None
        if self._lease is not None:
            self._lease.release()
            self._lease = None
