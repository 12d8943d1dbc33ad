"""Run an ILC experiment: start the graph, run trials in lockstep, record, report.

:class:`Orchestrator` leases a ROS domain, starts every node as its own process
(the node's parameter specs + the experiment's overrides), waits until the graph is
ready (reference latched and received, feed-forward of the first trial received,
plant and controller subscriptions matched), then runs trial 0 (PD only) and ILC
iterations 1, 2, ... following the lockstep protocol of docs/ARCHITECTURE.md:

for every trial k: start the bag ``bags/trial_<k>``, publish ``trial/start`` k,
wait for ``ilc/trial_data`` k and ``ilc/feedforward`` k + 1, wait until the bag
holds N + 1 states and N commands, close the bag, compute max|e|, RMS and
ε = Σ|r − y| and print a progress line.

The jobs around it live in their own modules: the experiment and the graph table
(:mod:`.experiment`), the control node (:mod:`.control`), faults, restarts and reruns
(:class:`.supervision.Supervisor`, while the graph runs; its module describes them; the
record of them: :mod:`.fault_record`), the run folder (:mod:`.run_folder`), the
bag-completeness policy (:mod:`.bag_policy`), the law-settings check before anything
starts (:mod:`.settings_gate`), the design check (:mod:`.design_check`) and the console
(:mod:`.console`).

Trust: the run folder holds ``graph.key`` (mode 0600); every node gets its path
(``graph_key_file``) and refuses steering messages without its tag
(:mod:`ilc_motion_common.graph_auth`). The orchestrator itself only counts trial data
and feed-forwards that carry the tag, and checks that the feed-forward each ILC
trial applied is the learner's Δu_k; a trial that applied another one is an event
(``foreign_feedforward_applied``) and makes the run exit non-zero.
"""
from __future__ import annotations

import os
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from .bag_policy import bag_holds_trial, check_bag
from .console import print_progress, print_progress_header
from .control import _Control, foreign_feedforward
from .design_check import check_design
from .disk_space import disk_full_line, is_disk_full
from .errors import DesignRefused, DiskFull, ExperimentError, NodeDied, Rerun, SettingsRefused
from .experiment import (GRAPH, NODE_NAMES, SHARED_PARAMETERS,  # noqa: F401
                         ExperimentConfig, check_shared_parameters, config_with_overrides,
                         load_node_defaults, merge_node_overrides, node_specs,
                         plan_excitation, resolve_shared, trial_phase)
from .launcher import DomainLease, LaunchError, NodeProcess, NodeSpec, wait_until
from .reference_start import check_reference_start, start_error_row
from .run_folder import DEFAULT_RUNS_DIR, RunFolder, TrialResult
from .run_guards import RunGuards
from .settings_gate import check_settings_first
from .fault_record import FaultRecord, SignalDeferral
from .supervision import EventHook, SupervisedGraph, Supervisor

__all__ = ['Orchestrator', 'ExperimentConfig', 'ExperimentError', 'DesignRefused',
           'SettingsRefused', 'NodeDied',
           'TrialResult', 'GRAPH', 'NODE_NAMES', 'SHARED_PARAMETERS', 'check_shared_parameters',
           'config_with_overrides', 'merge_node_overrides', 'resolve_shared',
           'load_node_defaults']


class Orchestrator(RunGuards, RunFolder):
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
        self.aborted_bags: list[str] = []        # bags set aside (trial run again)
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

    events = property(lambda self: self.faults.events, doc='FaultRecord.events')
    restarts = property(lambda self: self.faults.restarts, doc='FaultRecord.restarts')
    trial_reruns = property(lambda self: self.faults.trial_reruns,
                            doc='FaultRecord.trial_reruns')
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
            self._set_aside(self.run_dir / 'bags' / f'trial_{res.k:04d}')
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
        cfg = self.config
        # law settings that cannot work (Nyquist, the model-free bound, ...): refused
        # before the run folder and any node process exist
        check_settings_first(cfg, self.console)
        self._check_resume_first()  # a resumed run must have trials left (SettingsRefused)
        self._check_disk_first()   # DiskFull before the run folder and any node exist
        plot = None  # convergence.png of the design check, written at the end
        try:
            domain_id = self._open_run_folder()  # folder, domain, graph key, params.yaml
            if self._wall_clock and not cfg.composed:   # before any node: a quiet machine
                self._probe_timing(domain_id)
            t_start = time.monotonic()
            self._start_graph(domain_id)  # node processes, control node, recorder
            # While the node processes start: refuse a flagged ILC design (the nodes are
            # stopped in ``finally``; no trial has run).
            learner = self.effective_params.get('ilc_learner', {})
            plot = check_design(cfg, self.run_dir, self.console,
                                learning=bool(learner.get('enabled', True)))
            first = self.supervisor.wait_ready()  # the first trial: 0, or where a learner resumed
            self._keep_earlier_rows(first)
            t_ready = time.monotonic()
            self.phase_s['start'] = t_ready - t_start
            self._reference_ready(first, self.phase_s['start'])
            last = cfg.iterations  # trials 0 .. iterations (a resumed run ends there too)
            k = first
            header = True
            while k <= last:
                try:
                    self.supervisor.check_nodes()  # a node that died between trials
                    self._check_room(k)   # DiskFull: no room for trial k
                    res = self._run_trial(k)
                except NodeDied as died:  # the plant or the controller died in trial k
                    self._died_of_full_disk(died)
                    self.faults.current_trial = k
                    resumed = self.supervisor.recover(died, k)  # <= k
                    k = self._rewind(resumed) if resumed < k else k
                    continue
                except Rerun as rerun:
                    self.faults.note('trial_rerun', None, rerun.reason)
                    k = self._rewind(rerun.k)
                    continue
                with self.signals.uninterruptible():
                    self.results.append(res)
                    self._write_summary()
                if header:
                    print_progress_header(self.console)
                    header = False
                print_progress(self.console, res)
                self._hook('trial_done', k)
                if cfg.tolerance_m > 0 and res.max_abs_error_m <= cfg.tolerance_m:
                    self.console.print(f'[green]max|e| {res.max_abs_error_m:.3e} m <= tolerance '
                                       f'{cfg.tolerance_m:.3e} m after trial {k}[/]')
                    break
                k += 1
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
                    self._write_summary_if_room()
                if plot is not None:
                    plot()
            finally:
                self.signals.critical -= 1

    @property
    def _wall_clock(self) -> bool:
        """slider_sim runs ``clock_mode: wall_clock`` (--set or the experiment file)."""
        return self.config.nodes.get('slider_sim', {}).get('clock_mode') == 'wall_clock'

    # -- one trial ------------------------------------------------------------------------
    def _run_trial(self, k: int) -> TrialResult:
        from ilc_motion_common import topics
        control = self._control
        assert control is not None and control.reference is not None
        n = control.reference.n
        recorder = self._recorder
        bag_path = self.run_dir / 'bags' / f'trial_{k:04d}'
        self.faults.current_trial = k
        control.forget_trial(k)  # a rerun waits for fresh data
        self._set_aside(bag_path)  # a bag of an earlier, abandoned run of trial k
        ff_replayed = 0  # the latched Δu_k the recorder re-wrote at bag start
        summary = None
        aborted = True  # until the trial's data and Δu_{k+1} are in
        try:
            if recorder is not None:
                with self.signals.uninterruptible():
                    self._start_trial_bag(bag_path, k)
                    ff_replayed = recorder.bag_count(topics.FEEDFORWARD)
            t0 = time.monotonic()
            control.publish_start(k, n)
            self._hook('trial_started', k)
            timeout = self.config.trial_timeout_s
            # The plant and the controller run the trial; the learner and the reference
            # server are not in the loop: if they die now, they are restarted after it.
            usual = self.results[-1].trial_wall_s if self.results else 0.0
            if not self.supervisor.await_trial_data(k, n, timeout, usual):
                self.supervisor.stalled(k, timeout)
            wall = control.trial_data_time[k] - t0
            self._hook('trial_data', k)
            timing = self.supervisor.check_command_timing(k, timeout)
            self._check_applied_feedforward(k)
            self.supervisor.await_feedforward(k + 1, timeout)
            aborted = False
            if recorder is not None:
                dt_ns = control.reference.dt_ns
                try:
                    wait_until(lambda: self._disk_ok(recorder) and bag_holds_trial(
                                   recorder, dt_ns, n, ff_replayed, self._wall_clock),
                               self.config.bag_drain_timeout_s, poll_s=0.005,
                               what='the recorder to hold the whole trial')
                except TimeoutError:
                    pass  # reported by the count check below
        finally:
            if recorder is not None:
                with self.signals.uninterruptible():
                    summary = self._close_trial_bag(bag_path, aborted)
        from ilc_motion_common.array_codec import PHASE_NAMES
        signals = control.trial_data[k]
        phase = PHASE_NAMES.get(control.trial_phase.get(k, -1), '?')
        control.forget_trials_before(k)
        r, y = signals['r'], signals['y']          # (n_joints, N)
        if r.shape[-1] != n:
            raise ExperimentError(f'trial {k}: trial data has {r.shape[-1]} samples, '
                                  f'reference {n}')
        from ilc_controller.metrics import joint_metrics, trial_metrics
        figures = trial_metrics(r, y)   # over every joint
        per_joint = {name: m.max_abs_error_m
                     for name, m in zip(control.joint_names, joint_metrics(r, y))}
        self.start_errors[k] = start_error_row(k, r, y, control.reference.dt)
        states = commands = None
        complete = None
        distinct = None
        if summary is not None:
            states = summary.count(topics.SLIDER_STATE)
            commands = summary.count(topics.SLIDER_COMMAND)
            complete, distinct, lost = check_bag(
                k, bag_path, summary, n, control.reference.dt_ns,
                self._recorder.resolve_topic_name, self.config.strict_bags, self.console,
                self._wall_clock, feedforwards=ff_replayed + 1)
            if lost is not None:
                self.incomplete_bags.append(lost)
        timing_fields = {} if timing is None else {
            name: getattr(timing, name) for name in (
                'commands_on_time', 'commands_late', 'commands_missing', 'latency_p50_s',
                'latency_p99_s', 'latency_max_s')}
        return TrialResult(k, *figures, trial_wall_s=wall, states_recorded=states,
                           commands_recorded=commands, bag_complete=complete,
                           states_distinct=None if summary is None else distinct,
                           messages_refused=None if summary is None else
                           sum(summary.unauthenticated.values()),
                           phase=phase, max_abs_error_per_joint_m=per_joint, **timing_fields)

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
        self._lease = DomainLease(self.domain_id_request)
        from ilc_motion_common.graph_auth import create_key_file
        key_file = self.run_dir / 'graph.key'
        self._key = create_key_file(key_file)
        self._launch_specs, self.effective_params = node_specs(self.config, self.run_dir,
                                                               key_file)
        from .design_model import provide_design_model  # the learner's default design model
        provide_design_model(self.run_dir, self._launch_specs, self.effective_params)
        self._write_params()
        self.console.print(f'run folder [bold]{self.run_dir}[/] '
                           f'(ROS_DOMAIN_ID {self._lease.domain_id})')
        return self._lease.domain_id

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
        ref = self._control.reference
        self.n_samples, self.dt_s = ref.n, ref.dt
        self.reference_start = check_reference_start(
            ref, self.effective_params.get('slider_sim', {}), self.console)
        self.console.print(f'graph ready {start_s:.1f} s after the node processes started: '
                           f'N = {ref.n} samples, '
                           f'dt = {ref.dt * 1e3:g} ms, first trial {first}'
                           + (' (resumed)' if first else ''))

    def _start_ros(self, domain_id: int) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from .executor_thread import ExecutorThread, make_executor
        from .recorder import BagRecorder
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_STATIC_PEERS', None)
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        config = self.config
        excitation = plan_excitation(self.effective_params)
        self._control = _Control(self._context, self._key,
                                 lambda k: trial_phase(k, config.lffc_trials, config.pd_only,
                                                       excitation),
                                 self.effective_params['trajectory_server']['joint_names'])
        executor = make_executor(self._context, self.executor_kind)
        executor.add_node(self._control.node)
        if self.config.record:
            from .composed import batched_topics
            from .experiment import TOPIC_PRODUCERS
            self._recorder = BagRecorder(context=self._context,
                                         batched=batched_topics(self.config.composed),
                                         graph_key=self._key, producers=TOPIC_PRODUCERS)
            executor.add_node(self._recorder)
        self._spinner = ExecutorThread(executor).start()
        graph = SupervisedGraph(self.processes, self.specs, self._control, self._recorder,
                                self._spinner, domain_id)
        self._supervisor = Supervisor(
            config, self.run_dir, graph, self.faults, self.signals,
            self.effective_params.get('ilc_learner', {}), self._wall_clock,
            write_processes=self._write_processes, on_event=self._hook)

    def shutdown(self) -> None:
        """Close the bag, stop every node (SIGINT first), tear ROS down, release the domain."""
        if self._recorder is not None:
            open_bag = self._recorder.open_bag_path
            try:
                if open_bag is not None:  # interrupted mid-trial
                    self._close_trial_bag(open_bag, aborted=True)
            except Exception as exc:  # never mask the original error
                self.console.print(f'[red]closing the bag failed: {exc!r}[/]')
        stoppers = [threading.Thread(target=p.stop, kwargs={'timeout_s': 5.0})
                    for p in self.processes.values()]
        for t in stoppers:
            t.start()
        for t in stoppers:
            t.join()
        if self._spinner is not None:
            self._spinner.stop()
            self._spinner = None
        for node in ([self._recorder] if self._recorder is not None else []) + \
                ([self._control.node] if self._control is not None else []):
            try:
                node.destroy_node()
            except Exception:
                pass
        self._recorder = None
        self._control = None
        self._supervisor = None
        if self._context is not None:
            import rclpy
            rclpy.try_shutdown(context=self._context)
            self._context = None
        if self._lease is not None:
            self._lease.release()
            self._lease = None
