"""Run an ILC experiment: start the graph, run trials in lockstep, record, report.

:class:`Orchestrator` leases a ROS domain, starts every node as its own process
(package YAML ``<prefix>/share/<pkg>/config/<node>.yaml`` + the experiment's
overrides), waits until the graph is ready (reference latched and received,
feed-forward of the first trial received, plant and controller subscriptions
matched), then runs trial 0 (PD only) and ILC iterations 1, 2, ... following the
lockstep protocol of docs/ARCHITECTURE.md:

for every trial k: start the bag ``bags/trial_<k>``, publish ``trial/start`` k,
wait for ``ilc/trial_data`` k and ``ilc/feedforward`` k + 1, wait until the bag
holds N + 1 states and N commands, close the bag, compute max|e|, RMS and
ε = Σ|r − y| and print a progress line.

Run folder ``runs/<YYYYmmdd-HHMMSS>_<name>/``: ``bags/``, ``params.yaml``,
``summary.csv``, ``summary.json``, ``logs/`` (node logs), ``learner/`` (trial store),
``processes.json`` (the pids of the orchestrator and of every node process).

Faults (docs/ERRORS.md): a node process that exits is noticed within ~50 ms
(the wait loops poll the processes) and restarted with the same parameters
(the learner with ``resume: true`` on the same ``storage_dir``), at most
``max_restarts`` times per node:

- slider_sim or pd_controller dies while trial k runs: the trial's bag is closed
  and set aside as ``bags/trial_<k>_aborted`` (still a readable bag), the node is
  restarted and trial k runs again. The controller publishes trial data only after
  sample N − 1, so the learner never sees the partial trial.
- ilc_learner dies (idle, or after trial k's data was published): it is restarted,
  the orchestrator waits for the feed-forward it resumed (Δu_j tagged j, j = the
  first trial not in its store) and goes on with trial j; if trial k's data was
  published but never stored (the restarted learner resumed at k), trial k runs
  again (the lockstep plant is deterministic: the same data), its first bag set
  aside as ``trial_<k>_aborted``. No trial is lost, none is learned twice (the
  learner ignores trial data it has stored).
- trajectory_server dies: restarted; the trial in progress is not affected.
- a trial stalls (no trial data within ``trial_timeout_s`` although every node is
  alive, e.g. a process paused longer than the DDS lease): its bag is set aside as
  ``trial_<k>_aborted`` and the trial runs again, at most ``max_trial_reruns``
  times. Shorter stalls recover inside the trial: the plant resends a state whose
  command has not come (``slider_sim`` ``stall_resend_s``).

Trust: the run folder holds ``graph.key`` (mode 0600); every node gets its path
(``graph_key_file``) and refuses steering messages without its tag
(:mod:`ilc_motion_common.graph_auth`). The orchestrator itself only counts trial data
and feed-forwards that carry the tag, and checks that the feed-forward each ILC
trial applied is the learner's Δu_k; a trial that applied another one is an event
(``foreign_feedforward_applied``) and makes the run exit non-zero.

Every fault is printed and listed under ``events`` in summary.json.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np
import yaml
from rich.markup import escape

from .control import _Control
from .reference_start import check_reference_start, start_error_row, start_summary
from .launcher import (DomainLease, LaunchError, NodeProcess, NodeSpec, package_prefix,
                       wait_until)

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_RUNS_DIR = REPO_ROOT / 'runs'

#: (node name, package, executable) of the graph, in start order.
GRAPH: tuple[tuple[str, str, str], ...] = (
    ('trajectory_server', 'trajectory_server', 'trajectory_server'),
    ('slider_sim', 'slider_sim', 'slider_sim'),
    ('pd_controller', 'ilc_controller', 'pd_controller'),
    ('ilc_learner', 'ilc_controller', 'ilc_learner'),
)
NODE_NAMES = tuple(name for name, _, _ in GRAPH)


DESIGN_CHECKS = ('refuse', 'warn', 'off')
ANALYZE_SCRIPT = Path(__file__).resolve().parents[1] / 'analyze_convergence.py'


class DesignRefused(RuntimeError):
    """The convergence analysis flagged the ILC design and design_check is 'refuse'."""


class ExperimentError(RuntimeError):
    """The experiment failed (a node died or stalled, data was lost, bad config)."""


class NodeDied(ExperimentError):
    """A node process exited. Attributes: ``name`` (node), ``code`` (exit code,
    negative = killed by that signal), ``log_tail`` (last lines of its log)."""

    def __init__(self, name: str, code: int, log_path: Path, log_tail: str) -> None:
        super().__init__(f'node {name} exited with code {code}; last lines of {log_path}:\n'
                         + log_tail)
        self.name = name
        self.code = code
        self.log_tail = log_tail


class _Rerun(Exception):
    """Internal: go back and run trial ``k`` (again)."""

    def __init__(self, k: int, reason: str) -> None:
        super().__init__(reason)
        self.k = k
        self.reason = reason


#: Endpoints each node must have (again) before it counts as up: (topic, 'pub'|'sub').
NODE_ENDPOINTS: dict[str, tuple[tuple[str, str], ...]] = {
    'trajectory_server': (('reference', 'pub'),),
    'slider_sim': (('trial/start', 'sub'), ('slider/state', 'pub'),
                   ('slider/command', 'sub')),
    'pd_controller': (('trial/start', 'sub'), ('slider/state', 'sub'),
                      ('slider/command', 'pub'), ('ilc/trial_data', 'pub'),
                      ('ilc/feedforward', 'sub'), ('reference', 'sub')),
    'ilc_learner': (('ilc/trial_data', 'sub'), ('ilc/feedforward', 'pub'),
                    ('reference', 'sub')),
}
#: Nodes a running trial does not need (restarted once the trial's data is in).
_NOT_IN_LOOP = frozenset({'ilc_learner', 'trajectory_server'})

#: Quantities several nodes declare that must agree: parameter -> nodes. Set one
#: (experiment file or --set) and the orchestrator gives it to all; two different
#: values are refused before anything starts.
SHARED_PARAMETERS: dict[str, tuple[str, ...]] = {
    'dt_s': ('trajectory_server', 'slider_sim'),
    'current_limit_a': ('slider_sim', 'pd_controller', 'ilc_learner'),
}
#: Tolerance when comparing the applied feed-forward with the learner's Δu_k [A].
_FEEDFORWARD_ATOL_A = 1e-12

#: ``on_event(event, k, orchestrator)`` hook (tests: fault injection). Events:
#: 'trial_started' (trial/start k published), 'trial_data' (trial data k received),
#: 'trial_done' (trial k's result recorded), 'node_restarted' (k = current trial).
EventHook = Callable[[str, int, 'Orchestrator'], None]


# -- configuration ------------------------------------------------------------------------

@dataclass
class ExperimentConfig:
    """Settings of an experiment (the experiment YAML, overridden by the CLI).

    Attributes:
        name: run name (folder suffix).
        iterations: ILC iterations after trial 0 (trials 0 .. iterations).
        tolerance_m: stop when max|e| <= tolerance [m] (0 = run every iteration).
        pd_only: learner disabled (Δu = 0); only trial 0 unless iterations is given.
        record: write one bag per trial.
        ready_timeout_s: deadline for the graph to become ready [s].
        trial_timeout_s: deadline for one trial's data and next feed-forward [s].
        bag_drain_timeout_s: deadline for the recorder to hold the whole trial [s].
        strict_bags: abort on a bag that lacks samples (default: warn, go on; the run
            then ends with :attr:`Orchestrator.incomplete_bags` non-empty).
        max_restarts: restarts allowed per node when its process exits (0 = a node
            that exits fails the experiment, as before).
        restart_timeout_s: deadline for a restarted node to be up again [s].
        learner_resume_grace_s: after a learner restart, how long to wait for it to
            learn the latched trial data of the last trial before that trial is run
            again [s].
        max_trial_reruns: how often one trial may run again after it stalled (no trial
            data within trial_timeout_s while every node was alive).
        start_resend_s: with recording on, ``trial/start`` k is sent again (new seq)
            when the recorder has seen no state of trial k this long after the start
            [s] (a start lost while DDS re-matched a paused plant).
        design_check: convergence analysis of the ILC design before any trial
            (scripts/analyze_convergence.py): 'refuse' a design it flags (not
            monotonically convergent, or a sampled learning circle above 1),
            'warn' and run it anyway, or 'off'.
        nodes: per-node parameter overrides, ``{node name: {param: value}}``.
        composed: run slider_sim and pd_controller as two nodes in one process
            (``ilc_composition lockstep_host``, :mod:`ilc_motion.composed`) instead
            of one process each.
    """

    name: str = 'experiment'
    iterations: int = 30
    tolerance_m: float = 0.0
    pd_only: bool = False
    record: bool = True
    ready_timeout_s: float = 60.0
    trial_timeout_s: float = 60.0
    bag_drain_timeout_s: float = 10.0
    strict_bags: bool = False
    max_restarts: int = 3
    restart_timeout_s: float = 30.0
    learner_resume_grace_s: float = 3.0
    max_trial_reruns: int = 2
    start_resend_s: float = 2.0
    design_check: str = 'refuse'
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    composed: bool = False

    @classmethod
    def from_yaml(cls, path: Path | str) -> 'ExperimentConfig':
        """Read an experiment file; unknown keys or nodes raise ExperimentError."""
        with open(path) as handle:
            raw = yaml.safe_load(handle) or {}
        if not isinstance(raw, dict):
            raise ExperimentError(f'{path}: an experiment file is a mapping')
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ExperimentError(f'{path}: unknown keys {unknown} (known: {sorted(known)})')
        config = cls(**raw)
        config.nodes = {k: dict(v or {}) for k, v in (config.nodes or {}).items()}
        bad = sorted(set(config.nodes) - set(NODE_NAMES))
        if bad:
            raise ExperimentError(f'{path}: unknown nodes {bad} (nodes: {list(NODE_NAMES)})')
        config.validate()
        return config

    def validate(self) -> None:
        if self.iterations < 0:
            raise ExperimentError(f'iterations must be >= 0, got {self.iterations}')
        if not (self.tolerance_m >= 0.0 and math.isfinite(self.tolerance_m)):
            raise ExperimentError(f'tolerance_m must be finite and >= 0, got {self.tolerance_m}')
        if self.design_check not in DESIGN_CHECKS:
            raise ExperimentError(f'design_check must be one of {list(DESIGN_CHECKS)}, '
                                  f'got {self.design_check!r}')
        for name in ('ready_timeout_s', 'trial_timeout_s', 'bag_drain_timeout_s',
                     'restart_timeout_s', 'learner_resume_grace_s', 'start_resend_s'):
            if not getattr(self, name) > 0:
                raise ExperimentError(f'{name} must be > 0')
        if self.max_restarts < 0:
            raise ExperimentError(f'max_restarts must be >= 0, got {self.max_restarts}')
        if self.max_trial_reruns < 0:
            raise ExperimentError(f'max_trial_reruns must be >= 0, got {self.max_trial_reruns}')


def load_node_defaults(node: str, package: str) -> dict[str, Any]:
    """``ros__parameters`` of ``<prefix>/share/<package>/config/<node>.yaml``
    (``/**`` and ``<node>`` sections merged), {} when the file does not exist."""
    path = package_defaults_path(node, package)
    if not path.is_file():
        return {}
    with open(path) as handle:
        raw = yaml.safe_load(handle) or {}
    params: dict[str, Any] = {}
    for key in ('/**', node, f'/{node}'):
        params.update((raw.get(key) or {}).get('ros__parameters') or {})
    return params


def package_defaults_path(node: str, package: str) -> Path:
    return package_prefix(package) / 'share' / package / 'config' / f'{node}.yaml'


# -- results ------------------------------------------------------------------------------

@dataclass
class TrialResult:
    """Figures of one trial: errors [m], wall time [s], recorded message counts
    (``states_distinct``: distinct state stamps in the bag, N + 1 when none was lost)."""

    k: int
    max_abs_error_m: float
    rms_error_m: float
    sum_abs_error_m: float
    trial_wall_s: float
    states_recorded: int | None
    commands_recorded: int | None
    bag_complete: bool | None = None
    states_distinct: int | None = None

    def row(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SUMMARY_FIELDS = [f.name for f in dataclasses.fields(TrialResult)]


def _metrics(r: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    try:
        from ilc_controller.metrics import trial_metrics
    except ImportError:  # the analysis maths is not built: same formulas
        e = np.asarray(r) - np.asarray(y)
        return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e))), float(np.sum(np.abs(e)))
    m = trial_metrics(r, y)
    return m.max_abs_error_m, m.rms_error_m, m.sum_abs_error_m


def _versions() -> dict[str, str]:
    out = {'python': platform.python_version(), 'platform': platform.platform()}
    for dist in ('ros-jazzy-rclpy', 'rclpy', 'numpy', 'scipy', 'rosbags', 'mcap',
                 'mcap-ros2-support', 'rich', 'PyYAML'):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    out['rmw_implementation'] = os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')
    return out


def _git() -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(['git', '-C', str(REPO_ROOT), *args], capture_output=True,
                              text=True, timeout=10).stdout.strip()
    try:
        return {'commit': git('rev-parse', 'HEAD') or None,
                'dirty': bool(git('status', '--porcelain'))}
    except (OSError, subprocess.SubprocessError):
        return {'commit': None, 'dirty': None}


def _tail(text: str, lines: int = 20) -> str:
    return '\n'.join(text.rstrip().splitlines()[-lines:])


# -- the orchestrator ---------------------------------------------------------------------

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
        self.events: list[dict[str, Any]] = []   # faults and what was done about them
        self.restarts: dict[str, int] = {}       # restarts per node
        self.aborted_bags: list[str] = []        # bags set aside (trial run again)
        self.trial_reruns: dict[int, int] = {}   # reruns of a stalled trial, per trial
        self.foreign_feedforward_trials: list[int] = []  # applied Δu was not the learner's
        self._key: Any = None                    # the run's GraphKey
        self.current_trial: int | None = None
        self.pending_interrupt: int | None = None  # a signal deferred by a critical section
        self._critical = 0
        self._t_start = time.monotonic()
        self._context: Any = None
        self._spinner: Any = None
        self._recorder: Any = None
        self._control: _Control | None = None
        self._lease: DomainLease | None = None
        self.reference_start: dict[str, Any] | None = None  # r(0) vs the plant's start
        self.start_errors: dict[int, dict[str, Any]] = {}   # per trial: start vs rest

    # -- interrupts (SIGINT / SIGTERM) ------------------------------------------------------
    def interrupt(self, signum: int) -> None:
        """Body of a SIGINT/SIGTERM handler (main thread): raise KeyboardInterrupt now,
        or, inside a critical section (opening or closing a bag, starting a node
        process, shutting down), when that section ends, so that no bag is left
        half-written and no started process is left untracked."""
        if self._critical:
            self.pending_interrupt = signum
            return
        raise KeyboardInterrupt(f'signal {signum}')

    @contextlib.contextmanager
    def _uninterruptible(self) -> Iterator[None]:
        self._critical += 1
        try:
            yield
        finally:
            self._critical -= 1
        if not self._critical and self.pending_interrupt is not None:
            raise KeyboardInterrupt(f'signal {self.pending_interrupt}')

    @property
    def recorder(self) -> Any:
        """The BagRecorder node while the experiment runs (None without recording)."""
        return self._recorder

    # -- set-up ---------------------------------------------------------------------------
    def _node_specs(self, key_file: Path | None = None) -> list[NodeSpec]:
        """Every node's spec: package defaults + the experiment's overrides, the shared
        quantities (:data:`SHARED_PARAMETERS`) resolved, the graph key's path."""
        from ilc_motion_common.graph_auth import KEY_PARAMETER
        overrides = {name: dict(self.config.nodes.get(name, {})) for name in NODE_NAMES}
        defaults = {name: load_node_defaults(name, package) for name, package, _ in GRAPH}
        for param, value in check_shared_parameters(self.config).items():
            for node in SHARED_PARAMETERS[param]:
                overrides[node][param] = value
        specs = []
        for name, package, executable in GRAPH:
            own = overrides[name]
            if name == 'ilc_learner':
                own.setdefault('storage_dir', str((self.run_dir / 'learner').resolve()))
                if self.config.pd_only:
                    own['enabled'] = False
            if key_file is not None:
                own[KEY_PARAMETER] = str(key_file.resolve())
            defaults_file = package_defaults_path(name, package)
            params_files = [defaults_file] if defaults_file.is_file() else []
            self.effective_params[name] = {**defaults[name], **own}
            specs.append(NodeSpec(package, executable, name, params_files=params_files,
                                  parameters=own))
        if self.config.composed:  # slider_sim + pd_controller in one process
            from .composed import compose_specs
            specs = compose_specs(specs, self.effective_params)
        return specs

    def _write_params(self) -> None:
        doc = {
            'experiment': dataclasses.asdict(self.config),
            'nodes': self.effective_params,
            'domain_id': self._lease.domain_id if self._lease else None,
            'run_dir': str(self.run_dir.resolve()),
            'started': datetime.now().isoformat(timespec='seconds'),
            'host': platform.node(),
            'cpus': os.cpu_count(),
            'git': _git(),
            'versions': _versions(),
        }
        with open(self.run_dir / 'params.yaml', 'w') as handle:
            yaml.safe_dump(doc, handle, sort_keys=False)

    def _check_design(self) -> None:
        """Run the convergence analysis on the effective parameters (params.yaml)
        before any trial; its text goes to convergence.txt, its Nyquist plot to
        convergence.png. Raises DesignRefused for a flagged design when
        design_check is 'refuse'."""
        if self.config.design_check == 'off' or self.config.pd_only:
            return
        proc = subprocess.run(
            [sys.executable, str(ANALYZE_SCRIPT), '--config', str(self.run_dir / 'params.yaml'),
             '--plot', str(self.run_dir / 'convergence.png')],
            capture_output=True, text=True, timeout=300)
        text = proc.stdout + proc.stderr
        (self.run_dir / 'convergence.txt').write_text(text)
        if proc.returncode == 0:
            verdict = next((line.strip() for line in text.splitlines()
                            if line.startswith('design OK')), 'design OK')
            self.console.print(f'convergence analysis: {escape(verdict)} '
                               f'(convergence.txt, convergence.png)')
            return
        if proc.returncode != 2:
            raise ExperimentError(f'convergence analysis failed (exit {proc.returncode}):\n'
                                  + _tail(text))
        self.console.print(escape(text.rstrip()), style='yellow')
        if self.config.design_check == 'refuse':
            raise DesignRefused(
                'the convergence analysis flags this ILC design (see above and '
                f'{self.run_dir / "convergence.txt"}); change the gains, lead or Q-filter, '
                'or pass --allow-unsafe-design to run it anyway')
        self.console.print('[yellow]warning: running a flagged ILC design '
                           '(--allow-unsafe-design)[/]')

    def _start_ros(self, domain_id: int) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from .recorder import BagRecorder, ExecutorThread, make_executor
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_STATIC_PEERS', None)
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._control = _Control(self._context, self._key)
        executor = make_executor(self._context, self.executor_kind)
        executor.add_node(self._control.node)
        if self.config.record:
            self._recorder = BagRecorder(context=self._context)
            executor.add_node(self._recorder)
        self._spinner = ExecutorThread(executor).start()

    def _check_nodes(self, tolerate: frozenset[str] = frozenset()) -> None:
        """Raise NodeDied when a node process (not in ``tolerate``) has exited, with its
        log tail; ExperimentError when the executor thread failed."""
        for name, proc in self.processes.items():
            code = proc.poll()
            if code is not None and name not in tolerate:
                raise NodeDied(name, code, proc.log_path, _tail(proc.log_text()))
        if self._spinner is not None and self._spinner.error is not None:
            raise ExperimentError(f'executor thread failed: {self._spinner.error!r}')

    # -- faults: restart a node -----------------------------------------------------------
    def _note(self, event: str, node: str | None = None, detail: str = '') -> None:
        """Record a fault event (summary.json ``events``) and print it."""
        entry = {'t_s': round(time.monotonic() - self._t_start, 3),
                 'monotonic_s': time.monotonic(), 'event': event, 'node': node,
                 'trial': self.current_trial, 'detail': detail}
        self.events.append(entry)
        who = f' {node}' if node else ''
        self.console.print(f'[yellow]fault: {event}{escape(who)} (trial {self.current_trial})'
                           + (f': {escape(detail)}' if detail else '') + '[/]')

    def _hook(self, event: str, k: int) -> None:
        if self.on_event is not None:
            self.on_event(event, k, self)

    def _write_processes(self) -> None:
        """``processes.json``: pids of the orchestrator and of the node processes."""
        doc = {'orchestrator': os.getpid(),
               'domain_id': self._lease.domain_id if self._lease else None,
               'nodes': {name: p.pid for name, p in self.processes.items()
                         if p.process is not None},
               'restarts': dict(self.restarts)}
        tmp = self.run_dir / 'processes.json.tmp'
        tmp.write_text(json.dumps(doc, indent=2))
        os.replace(tmp, self.run_dir / 'processes.json')

    def _restart_node(self, died: NodeDied) -> int:
        """Start ``died.name`` again with the same parameters (the learner with
        ``resume: true``) and wait until its endpoints (new GIDs) are in the graph
        (trajectory_server: until its reference is received again).

        Returns:
            the feed-forward mark (:meth:`_Control.feedforward_mark`) taken before the
            start, so the caller can wait for what a restarted learner publishes.
        Raises:
            ExperimentError: restarts exhausted, or the node did not come back in time.
        """
        control = self._control
        assert control is not None and self._lease is not None
        name = died.name
        count = self.restarts.get(name, 0) + 1
        if count > self.config.max_restarts:
            raise ExperimentError(f'{died}\n(node {name} exited {count} times; max_restarts '
                                  f'is {self.config.max_restarts}: giving up)')
        self.restarts[name] = count
        self._note('node_died', name, f'exit code {died.code}; restart {count} of '
                   f'{self.config.max_restarts}')
        from .composed import process_nodes
        old = {(node, topic, kind): control.endpoint_gids(topic, kind, node)
               for node in process_nodes(name) for topic, kind in NODE_ENDPOINTS.get(node, ())}
        mark = control.feedforward_mark()
        ref_mark = control.reference_count
        spec = self.specs[name]
        if name == 'ilc_learner':
            spec = dataclasses.replace(spec, parameters={**spec.parameters, 'resume': True})
        log_dir = self.run_dir / 'logs'
        with open(log_dir / f'{name}.log', 'a') as handle:
            handle.write(f'--- [orchestrator] {name} exited with code {died.code}; '
                         f'restart {count} ---\n')
        with self._uninterruptible():
            self.processes[name] = NodeProcess(spec, self._lease.domain_id, log_dir).start()
            self._write_processes()

        def up() -> bool:
            return all(control.endpoint_gids(topic, kind, node) - gids
                       for (node, topic, kind), gids in old.items())

        def check() -> None:
            self._check_nodes(tolerate=frozenset(self.processes) - {name})

        timeout = self.config.restart_timeout_s
        if not control.wait_for(up, timeout, check=check):
            raise ExperimentError(f'restarted {name} not in the graph after {timeout:.0f} s\n'
                                  + self._log_tails())
        if name == 'trajectory_server' and not control.wait_for(
                lambda: control.reference_count > ref_mark, timeout, check=check):
            raise ExperimentError(f'restarted trajectory_server sent no reference in '
                                  f'{timeout:.0f} s\n' + self._log_tails())
        self._note('node_restarted', name, f'pid {self.processes[name].pid}')
        self._hook('node_restarted', self.current_trial if self.current_trial is not None
                   else -1)
        return mark

    def _await_learner_resumed(self, mark: int, want: int) -> int:
        """After a learner restart: wait for its first feed-forward, then (up to
        ``learner_resume_grace_s``) for the one tagged ``want``. Returns ``want`` if it
        came, else the highest tag the restarted learner published (the trial it
        resumed at)."""
        control = self._control
        assert control is not None
        timeout = self.config.restart_timeout_s
        if not control.wait_for(lambda: control.feedforward_mark() > mark, timeout,
                                check=self._check_nodes):
            raise ExperimentError(f'restarted ilc_learner published no feed-forward in '
                                  f'{timeout:.0f} s\n' + self._log_tails())
        control.wait_for(lambda: want in control.tags_since(mark),
                         self.config.learner_resume_grace_s, check=self._check_nodes)
        tags = control.tags_since(mark)
        resumed = want if want in tags else max(tags)
        self._note('learner_resumed', 'ilc_learner',
                   f'feed-forward tags {tags} after the restart; next trial {resumed}')
        return resumed

    def _recover(self, died: NodeDied, k: int) -> int:
        """Restart ``died.name``; returns the trial to run next (``k`` unless a
        restarted learner resumed elsewhere)."""
        mark = self._restart_node(died)
        if died.name != 'ilc_learner':
            return k
        resumed = self._await_learner_resumed(mark, k)
        if resumed > k:
            raise ExperimentError(f'the restarted learner resumed at trial {resumed}, '
                                  f'but trial {k} was never run')
        return self._rewind(resumed) if resumed < k else k

    def _rewind(self, k: int) -> int:
        """Forget the results of trials >= k (their bags are set aside); returns k."""
        for res in [r for r in self.results if r.k >= k]:
            self._set_aside(self.run_dir / 'bags' / f'trial_{res.k:04d}')
        self.results = [r for r in self.results if r.k < k]
        return k

    def _set_aside(self, bag: Path) -> Path | None:
        """Rename a closed bag of a trial that runs again to ``<bag>_aborted[_j]``."""
        if not bag.exists():
            return None
        target = bag.with_name(bag.name + '_aborted')
        j = 2
        while target.exists():
            target = bag.with_name(f'{bag.name}_aborted_{j}')
            j += 1
        os.replace(bag, target)
        self.aborted_bags.append(str(target.relative_to(self.run_dir)))
        return target

    def _wait_ready(self) -> int:
        """Wait for the graph; returns the first trial index (the first feed-forward tag)."""
        control = self._control
        assert control is not None
        timeout = self.config.ready_timeout_s
        deadline = time.monotonic() + timeout

        def remaining() -> float:
            return max(0.1, deadline - time.monotonic())

        def stage(what: str, predicate: Callable[[], bool]) -> None:
            if not control.wait_for(predicate, remaining(), check=self._check_nodes):
                raise ExperimentError(
                    f'graph not ready after {timeout:.0f} s: {what}\n' + self._log_tails())

        stage('no reference received from trajectory_server',
              lambda: control.reference is not None or control.reference_error is not None)
        if control.reference_error:
            raise ExperimentError(f'reference rejected: {control.reference_error}')
        stage('no feed-forward received from ilc_learner',
              lambda: bool(control.feedforward_tags))
        first = min(control.feedforward_tags)
        from ilc_motion_common import topics
        needs = [
            (topics.TRIAL_START, 'sub', {'slider_sim', 'pd_controller'}),
            (topics.SLIDER_STATE, 'pub', {'slider_sim'}),
            (topics.SLIDER_STATE, 'sub', {'pd_controller'}),
            (topics.SLIDER_COMMAND, 'pub', {'pd_controller'}),
            (topics.SLIDER_COMMAND, 'sub', {'slider_sim'}),
            (topics.TRIAL_DATA, 'sub', {'ilc_learner'}),
        ]
        if self._recorder is not None:
            needs += [(topics.SLIDER_STATE, 'sub', {self._recorder.get_name()}),
                      (topics.SLIDER_COMMAND, 'sub', {self._recorder.get_name()})]

        def matched() -> bool:
            return all(nodes <= control.node_names_on(topic, kind) for topic, kind, nodes in needs)

        def count_matched() -> bool:
            # Our own publisher is matched with the plant and the controller (+ recorder).
            want = 2 + (1 if self._recorder is not None else 0)
            return control.start_pub.get_subscription_count() >= want

        try:
            wait_until(lambda: (self._check_nodes() or True) and matched() and count_matched(),
                       remaining(), poll_s=0.02, what='plant and controller topics matched')
        except TimeoutError as exc:
            missing = [f'{kind} {topic}: {sorted(nodes - control.node_names_on(topic, kind))}'
                       for topic, kind, nodes in needs
                       if not nodes <= control.node_names_on(topic, kind)]
            raise ExperimentError(f'{exc}; missing {missing}\n' + self._log_tails()) from None
        return first

    def _log_tails(self, lines: int = 8) -> str:
        parts = []
        for name, proc in self.processes.items():
            state = 'running' if proc.is_running() else f'exited {proc.poll()}'
            parts.append(f'--- {name} ({state}), {proc.log_path}:\n{_tail(proc.log_text(), lines)}')
        return '\n'.join(parts)

    # -- one trial ------------------------------------------------------------------------
    def _run_trial(self, k: int) -> TrialResult:
        from ilc_motion_common import topics
        control = self._control
        assert control is not None and control.reference is not None
        n = control.reference.n
        recorder = self._recorder
        bag_path = self.run_dir / 'bags' / f'trial_{k:04d}'
        self.current_trial = k
        control.forget_trial(k)  # a rerun waits for fresh data
        self._set_aside(bag_path)  # a bag of an earlier, abandoned run of trial k
        ff_replayed = 0  # the latched Δu_k the recorder re-wrote at bag start
        summary = None
        aborted = True  # until the trial's data and Δu_{k+1} are in
        try:
            if recorder is not None:
                with self._uninterruptible():
                    recorder.start_bag(bag_path, trial=k)
                    ff_replayed = recorder.bag_count(topics.FEEDFORWARD)
            t0 = time.monotonic()
            control.publish_start(k, n)
            self._hook('trial_started', k)
            timeout = self.config.trial_timeout_s
            # The plant and the controller run the trial; the learner and the reference
            # server are not in the loop: if they die now, they are restarted after it.
            if not self._await_trial_data(k, n, timeout):
                self._stalled(k, timeout)
            wall = control.trial_data_time[k] - t0
            self._hook('trial_data', k)
            self._check_applied_feedforward(k)
            self._await_feedforward(k + 1, timeout)
            aborted = False
            if recorder is not None:
                dt_ns = control.reference.dt_ns

                def complete() -> bool:
                    return (recorder.bag_on_grid(topics.SLIDER_STATE, dt_ns, n + 1) >= n + 1
                            and recorder.bag_on_grid(topics.SLIDER_COMMAND, dt_ns, n) >= n
                            and recorder.bag_count(topics.TRIAL_DATA) >= 1
                            and recorder.bag_count(topics.FEEDFORWARD) >= ff_replayed + 1)
                try:
                    wait_until(complete, self.config.bag_drain_timeout_s, poll_s=0.005,
                               what='the recorder to hold the whole trial')
                except TimeoutError:
                    pass  # reported by the count check below
        finally:
            if recorder is not None:
                with self._uninterruptible():
                    summary = recorder.close_bag()
                    if aborted:
                        self._set_aside(bag_path)
        signals = control.trial_data[k]
        control.forget_trials_before(k)
        r, y = signals['r'], signals['y']
        if r.size != n:
            raise ExperimentError(f'trial {k}: trial data has {r.size} samples, reference {n}')
        figures = _metrics(r, y)
        self.start_errors[k] = start_error_row(k, r, y, control.reference.dt)
        states = commands = None
        complete = None
        distinct = None
        if summary is not None:
            states = summary.count(topics.SLIDER_STATE)
            commands = summary.count(topics.SLIDER_COMMAND)
            complete, distinct = self._check_bag(k, bag_path, summary, n)
        return TrialResult(k, *figures, trial_wall_s=wall, states_recorded=states,
                           commands_recorded=commands, bag_complete=complete,
                           states_distinct=None if summary is None else distinct)

    def _check_bag(self, k: int, bag_path: Path, summary: Any, n: int) -> tuple[bool, int]:
        """Does the closed bag of trial k hold every sample: states 0..N, commands
        0..N−1 (distinct stamps on the trial's grid: repeats are duplicates, not extra
        samples; foreign stamps off the grid do not count)? Prints what it holds on
        top. Returns (complete, distinct states)."""
        from ilc_motion_common import topics

        from .recorder import count_on_grid
        assert self._control is not None and self._recorder is not None
        dt_ns = self._control.reference.dt_ns
        sets = {topic: summary.stamp_sets.get(self._recorder.resolve_topic_name(topic), set())
                for topic in (topics.SLIDER_STATE, topics.SLIDER_COMMAND)}
        states = count_on_grid(sets[topics.SLIDER_STATE], dt_ns, n + 1)
        commands = count_on_grid(sets[topics.SLIDER_COMMAND], dt_ns, n)
        problems = list(summary.errors)
        if states != n + 1:
            problems.append(f'{n + 1 - states} of the N + 1 = {n + 1} states are not in it')
        if commands != n:
            problems.append(f'{n - commands} of the N = {n} commands are not in it')
        if problems:
            message = (f'trial {k}: bag {bag_path} lost samples: ' + '; '.join(problems)
                       + ' (the recorder did not get them before the writers\' history '
                       'moved on, e.g. starved of CPU)')
            if self.config.strict_bags:
                raise ExperimentError(message)
            self.incomplete_bags.append(message)
            self.console.print(f'[red]{escape(message)}[/] (the trial itself is fine: its '
                               'figures come from the controller\'s trial data)')
        extra = {topic: summary.count(topic) - count for topic, count in
                 ((topics.SLIDER_STATE, states), (topics.SLIDER_COMMAND, commands))}
        off_grid = {topic: len(sets[topic]) - count for topic, count in
                    ((topics.SLIDER_STATE, states), (topics.SLIDER_COMMAND, commands))}
        for topic in extra:
            dups = extra[topic] - off_grid[topic]
            if dups or off_grid[topic]:
                self.console.print(
                    f'[yellow]trial {k}: {topic}: {dups} repeated sample(s) (resent: the '
                    'start-up handshake, a stall or a restart; not extra samples)'
                    + (f', {off_grid[topic]} message(s) stamped outside this trial'
                       if off_grid[topic] else '') + '[/]')
        return not problems, states

    def _await_trial_data(self, k: int, n: int, timeout: float) -> bool:
        """Wait up to ``timeout`` for trial k's data; the plant and the controller must
        stay alive (NodeDied otherwise). While the recorder has seen no state of the
        trial, ``trial/start`` k is sent again every ``start_resend_s``. Returns False
        on timeout."""
        control, recorder = self._control, self._recorder
        assert control is not None
        from ilc_motion_common import topics
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            step = remaining if recorder is None else min(remaining,
                                                          self.config.start_resend_s)
            if control.wait_for(lambda: k in control.trial_data, step,
                                check=lambda: self._check_nodes(tolerate=_NOT_IN_LOOP)):
                return True
            if recorder is not None and recorder.bag_count(topics.SLIDER_STATE) == 0 \
                    and time.monotonic() < deadline:
                self._note('trial_start_resent', None, f'no state of trial {k} '
                           f'{self.config.start_resend_s:g} s after its start')
                control.publish_start(k, n)

    def _stalled(self, k: int, timeout: float) -> None:
        """Trial k gave no data within ``timeout`` with every node alive: raise
        :class:`_Rerun` (the bag is set aside) while reruns are left, else fail."""
        report = self._stall_report(k)
        done = self.trial_reruns.get(k, 0)
        if done >= self.config.max_trial_reruns:
            raise ExperimentError(f'trial {k}: no trial data after {timeout:.0f} s, '
                                  f'{done} rerun(s) already; ' + report)
        self.trial_reruns[k] = done + 1
        first_line = report.splitlines()[0] if report.strip() else ''
        self._note('trial_stalled', None, f'no trial data after {timeout:.0f} s ({first_line}); '
                   f'rerun {done + 1} of {self.config.max_trial_reruns}')
        raise _Rerun(k, f'trial {k} stalled')

    def _check_applied_feedforward(self, k: int) -> None:
        """An ILC / PD trial must have applied the learner's Δu_k (an LFFC trial applies
        its own u_lffc). Anything else is an event, and the run ends non-zero."""
        control = self._control
        assert control is not None
        if control.trial_fields.get(k, {}).get('lffc') == '1':
            return
        applied = control.trial_data[k].get('u_ff')
        learned = control.feedforwards.get(k)
        if applied is None:
            return
        if learned is None or learned.shape != applied.shape or not np.allclose(
                applied, learned, rtol=0.0, atol=_FEEDFORWARD_ATOL_A, equal_nan=False):
            diff = (float(np.max(np.abs(applied - learned)))
                    if learned is not None and learned.shape == applied.shape else math.nan)
            self.foreign_feedforward_trials.append(k)
            self._note('foreign_feedforward_applied', 'pd_controller',
                       f'trial {k} applied a feed-forward that is not the learner\'s Δu_{k} '
                       f'(max |difference| {diff:.3e} A, max |u_ff| '
                       f'{float(np.max(np.abs(applied))):.3e} A)')

    def _await_feedforward(self, want: int, timeout: float) -> None:
        """Wait for Δu tagged ``want`` (= k + 1 after trial k). A node that died meanwhile
        is restarted; a restarted learner that did not learn trial ``want − 1`` from
        the latched trial data raises :class:`_Rerun`."""
        control = self._control
        assert control is not None
        while True:
            try:
                self._check_nodes()
                if not control.wait_for(lambda: want in control.feedforward_tags, timeout,
                                        check=self._check_nodes):
                    raise ExperimentError(f'trial {want - 1}: ilc_learner published no '
                                          f'feed-forward {want} within {timeout:.0f} s\n'
                                          + self._log_tails())
                return
            except NodeDied as died:
                mark = self._restart_node(died)
                if died.name == 'ilc_learner':
                    resumed = self._await_learner_resumed(mark, want)
                    if resumed != want:
                        raise _Rerun(resumed, f'the restarted learner resumed at trial '
                                     f'{resumed}: trial {want - 1} was not learned') from None

    def _stall_report(self, k: int) -> str:
        """Which node died or stalled in trial k, with the tails of the logs."""
        from ilc_motion_common import topics
        dead = [name for name, p in self.processes.items() if not p.is_running()]
        lines = []
        if dead:
            lines.append(f'dead nodes: {dead}')
        if self._recorder is not None:
            s = self._recorder.bag_count(topics.SLIDER_STATE)
            c = self._recorder.bag_count(topics.SLIDER_COMMAND)
            n = self._control.reference.n if self._control and self._control.reference else '?'
            if s == 0:
                lines.append('slider_sim published no state (stalled before state 0)')
            elif c < s - 1 or c == 0:
                lines.append(f'pd_controller stalled: {c} commands for {s} states')
            elif c < (n if isinstance(n, int) else c + 1):
                lines.append(f'slider_sim stalled after {s} states / {c} commands of N = {n}')
            else:
                lines.append(f'all {c} commands sent; pd_controller did not publish trial data')
        return '\n'.join(lines) + '\n' + self._log_tails(15)

    # -- outputs --------------------------------------------------------------------------
    def _write_summary(self) -> None:
        rows = [r.row() for r in self.results]
        with open(self.run_dir / 'summary.csv', 'w', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=SUMMARY_FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        doc = {'name': self.config.name, 'n_samples': self.n_samples, 'dt_s': self.dt_s,
               'trials': rows, 'events': self.events, 'restarts': self.restarts,
               'aborted_bags': self.aborted_bags, 'trial_reruns': self.trial_reruns,
               'foreign_feedforward_trials': self.foreign_feedforward_trials}
        with open(self.run_dir / 'summary.json', 'w') as handle:
            doc.update(start_summary(self.reference_start, self.start_errors, self.results))
            json.dump(doc, handle, indent=2)

    def _progress(self, res: TrialResult, first: bool) -> None:
        if first:
            self.console.print(escape(f'{"k":>3} {"max|e| [m]":>11} {"RMS [m]":>11} '
                                      f'{"eps=sum|e| [m]":>14} {"wall [s]":>8} '
                                      f'{"states":>7} {"cmds":>6}'), style='bold')
        rec = '' if res.states_recorded is None else \
            f' {res.states_recorded:>7d} {res.commands_recorded:>6d}'
        self.console.print(f'{res.k:>3d} {res.max_abs_error_m:>11.3e} {res.rms_error_m:>11.3e} '
                           f'{res.sum_abs_error_m:>14.4e} {res.trial_wall_s:>8.2f}{rec}')

    # -- main entry -----------------------------------------------------------------------
    def run(self) -> list[TrialResult]:
        """Run the experiment. Raises ExperimentError (or KeyboardInterrupt); every node
        is stopped and every bag closed in any case."""
        cfg = self.config
        t_setup = time.monotonic()
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / 'logs').mkdir(exist_ok=True)
            self._lease = DomainLease(self.domain_id_request)
            domain_id = self._lease.domain_id
            from ilc_motion_common.graph_auth import create_key_file
            key_file = self.run_dir / 'graph.key'
            self._key = create_key_file(key_file)
            specs = self._node_specs(key_file)
            self._write_params()
            self.console.print(f'run folder [bold]{self.run_dir}[/] (ROS_DOMAIN_ID {domain_id})')
            self._check_design()
            with self._uninterruptible():
                for spec in specs:
                    self.specs[spec.name] = spec
                    self.processes[spec.name] = NodeProcess(spec, domain_id,
                                                            self.run_dir / 'logs').start()
                self._write_processes()
                self._start_ros(domain_id)
            first = self._wait_ready()
            ref = self._control.reference
            self.n_samples, self.dt_s = ref.n, ref.dt
            self.reference_start = check_reference_start(
                ref, self.effective_params.get('slider_sim', {}), self.console)
            self.console.print(
                f'graph ready in {time.monotonic() - t_setup:.1f} s: N = {ref.n} samples, '
                f'dt = {ref.dt * 1e3:g} ms, first trial {first}'
                + (' (resumed)' if first else ''))
            last = cfg.iterations  # trials 0 .. iterations (a resumed run ends there too)
            k = first
            header = True
            while k <= last:
                try:
                    self._check_nodes()  # a node that died between trials
                    res = self._run_trial(k)
                except NodeDied as died:  # the plant or the controller died in trial k
                    self.current_trial = k
                    k = self._recover(died, k)
                    continue
                except _Rerun as rerun:
                    self._note('trial_rerun', None, rerun.reason)
                    k = self._rewind(rerun.k)
                    continue
                with self._uninterruptible():
                    self.results.append(res)
                    self._write_summary()
                self._progress(res, first=header)
                header = False
                self._hook('trial_done', k)
                if cfg.tolerance_m > 0 and res.max_abs_error_m <= cfg.tolerance_m:
                    self.console.print(f'[green]max|e| {res.max_abs_error_m:.3e} m <= tolerance '
                                       f'{cfg.tolerance_m:.3e} m after trial {k}[/]')
                    break
                k += 1
            return self.results
        except LaunchError as exc:
            raise ExperimentError(str(exc)) from exc
        finally:
            self._critical += 1  # a signal now is only noted (pending_interrupt)
            try:
                self.shutdown()
                if self.results or self.events:
                    self._write_summary()
            finally:
                self._critical -= 1

    def shutdown(self) -> None:
        """Close the bag, stop every node (SIGINT first), tear ROS down, release the domain."""
        if self._recorder is not None:
            try:
                open_bag = self._recorder.open_bag_path
                self._recorder.close_bag()
                if open_bag is not None:  # interrupted mid-trial
                    self._set_aside(open_bag)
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
        if self._context is not None:
            import rclpy
            rclpy.try_shutdown(context=self._context)
            self._context = None
        if self._lease is not None:
            self._lease.release()
            self._lease = None


def resolve_shared(overrides: Mapping[str, Mapping[str, Any]],
                   defaults: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The one value of each :data:`SHARED_PARAMETERS` quantity: the value the
    experiment sets (for any of its nodes), else the common package default.

    Raises:
        ExperimentError: two nodes are given (or default to) different values.
    """
    out: dict[str, Any] = {}
    for param, nodes in SHARED_PARAMETERS.items():
        given = {node: overrides[node][param] for node in nodes
                 if param in overrides.get(node, {})}
        source = given or {node: defaults[node][param] for node in nodes
                           if param in defaults.get(node, {})}
        values = set(source.values())
        if len(values) > 1:
            what = ', '.join(f'{node}.{param}={value!r}' for node, value in source.items())
            raise ExperimentError(f'{param} must be the same for {", ".join(nodes)} '
                                  f'(set it once, for any of them): {what}')
        if values:
            out[param] = values.pop()
    return out


def check_shared_parameters(config: ExperimentConfig) -> dict[str, Any]:
    """:func:`resolve_shared` for an experiment (package defaults from the ament
    index): the value of each shared quantity, or ExperimentError before any node starts."""
    overrides = {name: dict(config.nodes.get(name, {})) for name in NODE_NAMES}
    defaults = {name: load_node_defaults(name, package) for name, package, _ in GRAPH}
    return resolve_shared(overrides, defaults)


def config_with_overrides(base: ExperimentConfig, **changes: Any) -> ExperimentConfig:
    """A copy of ``base`` with the non-None ``changes`` applied."""
    values = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(base, **values)


def merge_node_overrides(config: ExperimentConfig,
                         extra: Mapping[str, Mapping[str, Any]]) -> ExperimentConfig:
    """``config`` with ``extra`` node overrides merged in (extra wins)."""
    nodes = {k: dict(v) for k, v in config.nodes.items()}
    for node, params in extra.items():
        if node not in NODE_NAMES:
            raise ExperimentError(f'unknown node {node!r} (nodes: {list(NODE_NAMES)})')
        nodes.setdefault(node, {}).update(params)
    return dataclasses.replace(config, nodes=nodes)
