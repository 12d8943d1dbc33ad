"""Supervision and recovery of a running experiment: node processes that exit are
restarted, trials they broke run again, stalled trials are rerun, signals are deferred
while a bag or a process is half set up.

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
- a trial stalls (no new state of the trial for ``trial_timeout_s`` and no trial data,
  although every node is alive, e.g. a process paused longer than the DDS lease):
  its bag is set aside as ``trial_<k>_aborted`` and the trial runs again, at most
  ``max_trial_reruns`` times. Shorter stalls recover inside the trial: the plant
  resends a state whose command has not come (``slider_sim`` ``stall_resend_s``).

Every fault is printed and listed under ``events`` in summary.json.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .errors import ExperimentError, NodeDied, Rerun
from .experiment import ExperimentConfig
from .fault_record import FaultRecord, SignalDeferral
from .graph_ready import wait_graph_ready
from .graph_table import NODE_ENDPOINTS, NOT_IN_LOOP
from .launcher import NodeProcess, NodeSpec

#: ``on_event(event, k, orchestrator)`` hook (tests: fault injection; the third argument
#: is the running :class:`ilc_motion.orchestrator.Orchestrator`, typed Any so that this
#: module does not import the one that imports it). Events: 'trial_started' (trial/start
#: k published), 'trial_data' (trial data k received), 'trial_done' (trial k's result
#: recorded), 'node_restarted' (k = current trial).
EventHook = Callable[[str, int, Any], None]


def tail(text: str, lines: int = 20) -> str:
    """The last ``lines`` lines of ``text``."""
    return '\n'.join(text.rstrip().splitlines()[-lines:])


#: How long a refused wall-clock trial waits for the learner's matching status [s].
_REFUSAL_STATUS_WAIT_S = 5.0
#: A wait this much longer than usual [s] says which node it waits for (then every
#: WAIT_REPEAT_S).
WAIT_NOTICE_S = 2.0
#: How often a trial's progress (its distinct states in the bag) is looked at [s].
_PROGRESS_POLL_S = 0.25
WAIT_REPEAT_S = 10.0


@dataclass
class SupervisedGraph:
    """The running graph a :class:`Supervisor` watches: the node processes (the host's
    dict: a restart replaces its entry), their specs, the control node, the recorder
    (None without recording), the executor thread and the ROS_DOMAIN_ID.
    """

    processes: dict[str, NodeProcess]
    specs: dict[str, NodeSpec]
    control: Any
    recorder: Any
    spinner: Any
    domain_id: int


class Supervisor:
    """Fault handling of a running experiment (see the module docstring).

    Args:
        config: the experiment (timeouts, ``max_restarts``, ``max_trial_reruns``, ...).
        run_dir: the run folder (its ``logs/``).
        graph: what is watched and restarted.
        record: where faults are noted.
        signals: the host's signal deferral (a restart is a critical section).
        learner_params: ilc_learner's effective parameters.
        wall_clock: slider_sim runs ``clock_mode: wall_clock``.
        write_processes: the host's callback after a restart (``processes.json``).
        on_event: the host's callback ``on_event(event, k)`` ('node_restarted').
    """

    def __init__(self, config: ExperimentConfig, run_dir: Path, graph: SupervisedGraph,
                 record: FaultRecord, signals: SignalDeferral,
                 learner_params: dict[str, Any], wall_clock: bool,
                 write_processes: Callable[[], None],
                 on_event: Callable[[str, int], None]) -> None:
        self.config = config
        self.run_dir = run_dir
        self.graph = graph
        self.record = record
        self._signals = signals
        self._learner = learner_params
        self._wall_clock = wall_clock
        self._write_processes = write_processes
        self._on_event = on_event
        self._control = graph.control
        self._recorder = graph.recorder

    def check_nodes(self, tolerate: frozenset[str] = frozenset()) -> None:
        """Raise NodeDied when a node process (not in ``tolerate``) has exited, with its
        log tail; ExperimentError when the executor thread failed.
        """
        for name, proc in self.graph.processes.items():
            code = proc.poll()
            if code is not None and name not in tolerate:
                raise NodeDied(name, code, proc.log_path, tail(proc.log_text()))
        spinner = self.graph.spinner
        if spinner is not None and spinner.error is not None:
            raise ExperimentError(f'executor thread failed: {spinner.error!r}')

    def _log_tails(self, lines: int = 8) -> str:
        parts = []
        for name, proc in self.graph.processes.items():
            state = 'running' if proc.is_running() else f'exited {proc.poll()}'
            parts.append(f'--- {name} ({state}), {proc.log_path}:\n{tail(proc.log_text(), lines)}')
        return '\n'.join(parts)

    def wait_ready(self) -> int:
        """Wait for the graph (:func:`.graph_ready.wait_graph_ready`); returns the first
        trial index (the first feed-forward tag).
        """
        assert self._control is not None
        return wait_graph_ready(self.config, self._control, self._recorder, self.check_nodes,
                                self._log_tails)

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
        assert control is not None
        name = died.name
        count = self.record.restarts.get(name, 0) + 1
        if count > self.config.max_restarts:
            raise ExperimentError(f'{died}\n(node {name} exited {count} times; max_restarts '
                                  f'is {self.config.max_restarts}: giving up)')
        self.record.restarts[name] = count
        self.record.note('node_died', name, f'exit code {died.code}; restart {count} of '
                   f'{self.config.max_restarts}')
        from .composed import in_process_endpoints, process_nodes
        in_process = in_process_endpoints(self.config.composed)
        old = {(node, topic, kind): control.endpoint_gids(topic, kind, node)
               for node in process_nodes(name) for topic, kind in NODE_ENDPOINTS.get(node, ())
               if (node, topic, kind) not in in_process}
        mark = control.feedforward_mark()
        ref_mark = control.reference_count
        spec = self.graph.specs[name]
        if name == 'ilc_learner':
            spec = dataclasses.replace(spec, parameters={**spec.parameters, 'resume': True})
        log_dir = self.run_dir / 'logs'
        with open(log_dir / f'{name}.log', 'a') as handle:
            handle.write(f'--- [orchestrator] {name} exited with code {died.code}; '
                         f'restart {count} ---\n')
        with self._signals.uninterruptible():
            self.graph.processes[name] = NodeProcess(spec, self.graph.domain_id, log_dir).start()
            self._write_processes()

        def up() -> bool:
            return all(control.endpoint_gids(topic, kind, node) - gids
                       for (node, topic, kind), gids in old.items())

        def check() -> None:
            self.check_nodes(tolerate=frozenset(self.graph.processes) - {name})

        timeout = self.config.restart_timeout_s
        if not control.wait_for(up, timeout, check=check):
            raise ExperimentError(f'restarted {name} not in the graph after {timeout:.0f} s\n'
                                  + self._log_tails())
        if name == 'trajectory_server' and not control.wait_for(
                lambda: control.reference_count > ref_mark, timeout, check=check):
            raise ExperimentError(f'restarted trajectory_server sent no reference in '
                                  f'{timeout:.0f} s\n' + self._log_tails())
        self.record.note('node_restarted', name, f'pid {self.graph.processes[name].pid}')
        current = self.record.current_trial
        self._on_event('node_restarted', current if current is not None else -1)
        return mark

    def _await_learner_resumed(self, mark: int, want: int) -> int:
        """After a learner restart: wait for its first feed-forward, then (up to
        ``learner_resume_grace_s``) for the one tagged ``want``. Returns ``want`` if it
        came, else the highest tag the restarted learner published (the trial it
        resumed at).
        """
        control = self._control
        assert control is not None
        timeout = self.config.restart_timeout_s
        if not control.wait_for(lambda: control.feedforward_mark() > mark, timeout,
                                check=self.check_nodes):
            raise ExperimentError(f'restarted ilc_learner published no feed-forward in '
                                  f'{timeout:.0f} s\n' + self._log_tails())
        control.wait_for(lambda: want in control.tags_since(mark),
                         self.config.learner_resume_grace_s, check=self.check_nodes)
        tags = control.tags_since(mark)
        resumed = want if want in tags else max(tags)
        self.record.note('learner_resumed', 'ilc_learner',
                   f'feed-forward tags {tags} after the restart; next trial {resumed}')
        return resumed

    def recover(self, died: NodeDied, k: int) -> int:
        """Restart ``died.name``; returns the trial to run next: ``k``, or the earlier
        trial a restarted learner resumed at (the host forgets the later results).
        """
        mark = self._restart_node(died)
        if died.name != 'ilc_learner':
            return k
        resumed = self._await_learner_resumed(mark, k)
        if resumed > k:
            raise ExperimentError(f'the restarted learner resumed at trial {resumed}, '
                                  f'but trial {k} was never run')
        return resumed

    def await_trial_data(self, k: int, n: int, timeout: float, usual_s: float) -> bool:
        """Wait for trial k's data until no new state of the trial has come for
        ``timeout`` [s] (a stall; a trial that goes on slowly is not one: a deadline
        from the start raced an attempt finishing just past it, whose late data the
        learner learned while the orchestrator reran the trial); the plant and the
        controller must stay alive (NodeDied otherwise). While the recorder has seen
        no state of the trial, ``trial/start`` k is sent again every
        ``start_resend_s``; ``usual_s``: how long the last trial took [s] (a longer wait
        is told). Returns False on a stall.
        """
        control, recorder = self._control, self._recorder
        assert control is not None
        from ilc_motion_common import topics
        now = time.monotonic()
        deadline, resent, seen = now + timeout, now, 0
        check = self._telling('slider_sim and pd_controller', f"trial {k}'s data",
                              lambda: self.check_nodes(tolerate=NOT_IN_LOOP), usual_s)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            step = remaining if recorder is None else min(remaining, _PROGRESS_POLL_S)
            if control.wait_for(lambda: k in control.trial_data, step, check=check):
                return True
            if recorder is None:
                continue
            now = time.monotonic()
            states = recorder.bag_distinct_stamps(topics.SLIDER_STATE)
            if states > seen:                  # progress: the stall clock starts again
                seen, deadline = states, now + timeout
            elif states == 0 and now - resent >= self.config.start_resend_s \
                    and now < deadline:
                self.record.note('trial_start_resent', None, f'no state of trial {k} '
                           f'{self.config.start_resend_s:g} s after its start')
                control.publish_start(k, n)
                resent = now

    def stalled(self, k: int, timeout: float) -> None:
        """Trial k gave no data within ``timeout`` with every node alive: raise
        :class:`Rerun` (the bag is set aside) while reruns are left, else fail.
        """
        report = self._stall_report(k)
        done = self.record.trial_reruns.get(k, 0)
        if done >= self.config.max_trial_reruns:
            raise ExperimentError(f'trial {k}: no trial data after {timeout:.0f} s, '
                                  f'{done} rerun(s) already; ' + report)
        self.record.trial_reruns[k] = done + 1
        first_line = report.splitlines()[0] if report.strip() else ''
        self.record.note('trial_stalled', None,
                         f'no trial data after {timeout:.0f} s ({first_line}); '
                         f'rerun {done + 1} of {self.config.max_trial_reruns}')
        raise Rerun(k, f'trial {k} stalled')

    def check_command_timing(self, k: int, timeout: float) -> Any:
        """Wall clock: trial k's command timing (None in lockstep). When the learner
        refuses to learn from it (:func:`ilc_motion_common.command_timing.timing_refusal`
        with its ``max_command_miss_fraction``), trial k runs again (:class:`Rerun`, its
        bag set aside) while reruns are left, else the run fails.
        """
        if not self._wall_clock:
            return None
        control = self._control
        assert control is not None
        if not control.wait_for(lambda: k in control.command_timings, timeout,
                                check=lambda: self.check_nodes(tolerate=NOT_IN_LOOP)):
            raise ExperimentError(f'trial {k}: slider_sim published no command timing '
                                  f'within {timeout:.0f} s of the trial data')
        timing = control.command_timings[k]
        learner = self._learner
        if not learner.get('enabled', True):
            return timing
        from ilc_motion_common.command_timing import timing_refusal
        why = timing_refusal(timing, float(learner['max_command_miss_fraction']))
        if why is None:
            return timing
        done = self.record.trial_reruns.get(k, 0)
        if done >= self.config.max_trial_reruns:
            raise ExperimentError(f'trial {k}: the learner refuses its command timing ({why}), '
                                  f'{done} rerun(s) already')
        self.record.trial_reruns[k] = done + 1
        # the learner refuses it by the same rule: wait (a few seconds at most) until its
        # status says so and the recorder holds that status, so the set-aside bag shows it
        from ilc_motion_common import topics
        event = f'rejected_timing_trial_{k}'
        recorder = self._recorder
        seen = control.wait_for(
            lambda: event in control.learner_events
            and (recorder is None or recorder.bag_count(topics.LEARNER_STATUS) >= 2),
            _REFUSAL_STATUS_WAIT_S)
        self.record.note('trial_timing_refused', None,
                   f'{why}; rerun {done + 1} of {self.config.max_trial_reruns}'
                   + ('' if seen else f" (the learner's {event} status was not seen and "
                      f'recorded within {_REFUSAL_STATUS_WAIT_S:g} s)'))
        raise Rerun(k, f'trial {k} command timing refused')

    def await_feedforward(self, want: int, timeout: float) -> None:
        """Wait for Δu tagged ``want`` (= k + 1 after trial k). A node that died meanwhile
        is restarted; a restarted learner that did not learn trial ``want − 1`` from
        the latched trial data raises :class:`Rerun`.
        """
        control = self._control
        assert control is not None
        while True:
            try:
                self.check_nodes()
                if not control.wait_for(lambda: want in control.feedforward_tags, timeout,
                                        check=self._telling('ilc_learner',
                                                            f'feed-forward {want}',
                                                            self.check_nodes)):
                    raise ExperimentError(f'trial {want - 1}: ilc_learner published no '
                                          f'feed-forward {want} within {timeout:.0f} s\n'
                                          + self._log_tails())
                return
            except NodeDied as died:
                mark = self._restart_node(died)
                if died.name == 'ilc_learner':
                    resumed = self._await_learner_resumed(mark, want)
                    if resumed != want:
                        raise Rerun(resumed, f'the restarted learner resumed at trial '
                                     f'{resumed}: trial {want - 1} was not learned') from None

    def _telling(self, node: str, what: str, check: Callable[[], None],
                 usual_s: float = 0.0) -> Callable[[], None]:
        """``check``, which also prints "waiting for <node>: <what> (<t> s)" once the
        wait is :data:`WAIT_NOTICE_S` longer than ``usual_s`` [s], and every
        :data:`WAIT_REPEAT_S` after.
        """
        t0 = time.monotonic()
        next_at = [t0 + usual_s + WAIT_NOTICE_S]

        def tell() -> None:
            check()
            now = time.monotonic()
            if now >= next_at[0]:
                next_at[0] = now + WAIT_REPEAT_S
                self.record.console.print(f'[yellow]waiting for {node}: {what} '
                                   f'({now - t0:.0f} s so far)[/]')
        return tell

    def _stall_report(self, k: int) -> str:
        """Which node died or stalled in trial k, with the tails of the logs."""
        from ilc_motion_common import topics
        dead = [name for name, p in self.graph.processes.items() if not p.is_running()]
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
