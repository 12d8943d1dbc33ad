"""One trial of the running graph, as the lockstep protocol runs it
(docs/ARCHITECTURE.md): start the bag ``bags/trial_<k>``, publish ``trial/start`` k,
wait for ``ilc/trial_data`` k and ``ilc/feedforward`` k + 1, wait until the bag holds
N + 1 states, N commands and every other topic's messages of the trial
(:mod:`.bag_policy`), close the bag, compute the trial's figures
(:mod:`.trial_figures`). Faults inside the trial are the :class:`.supervision.Supervisor`'s.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from .bag_policy import bag_holds_trial, check_bag, trial_needs
from .errors import ExperimentError
from .experiment import ExperimentConfig
from .fault_record import SignalDeferral
from .launcher import wait_until
from .reference_start import start_error_row
from .run_folder import TrialResult
from .run_guards import RunGuards
from .supervision import Supervisor
from .trial_figures import BagCounts, trial_result


@dataclass(frozen=True)
class TrialOutcome:
    """A finished trial: its row, its start error (:func:`.reference_start.start_error_row`)
    and the message of a bag that lost samples (None: complete or not recorded).
    """

    result: TrialResult
    start_error: dict[str, Any]
    lost: str | None


class TrialRunner:
    """Runs the trials of one running graph.

    Args:
        config: the experiment (timeouts, ``strict_bags``).
        run_dir: the run folder (its ``bags/``).
        console: rich Console (a bag's count check).
        control: the control node (:class:`.control._Control`).
        recorder: the BagRecorder (None without recording).
        supervisor: the running graph's fault handling.
        guards: the run folder's disk checks (bags opened and closed through them).
        signals: the signal deferral (a bag's start and close are critical sections).
        on_event: ``on_event(event, k)`` ('trial_started', 'trial_data').
        wall_clock: slider_sim runs ``clock_mode: wall_clock``.
        check_applied: ``check_applied(k)`` once trial k's data is in (the feed-forward
            it applied was the learner's).
        pd_params: pd_controller's effective parameters (``lffc_publish_every``: the
            ``lffc/parameters`` an LFFC trial's bag holds).
    """

    def __init__(self, config: ExperimentConfig, run_dir: Path, console: Any, control: Any,
                 recorder: Any, supervisor: Supervisor, guards: RunGuards,
                 signals: SignalDeferral, on_event: Callable[[str, int], None],
                 wall_clock: bool, check_applied: Callable[[int], None],
                 pd_params: Mapping[str, Any]) -> None:
        self.config = config
        self.run_dir = run_dir
        self.console = console
        self.control = control
        self.recorder = recorder
        self.supervisor = supervisor
        self.guards = guards
        self.signals = signals
        self._on_event = on_event
        self.wall_clock = wall_clock
        self._check_applied = check_applied
        self.pd_params = pd_params

    def run(self, k: int, usual_s: float) -> TrialOutcome:
        """Run trial k (``usual_s``: how long the last trial took [s], 0 for none)."""
        control = self.control
        assert control.reference is not None
        n = control.reference.n
        bag_path = self.run_dir / 'bags' / f'trial_{k:04d}'
        control.forget_trial(k)  # a rerun waits for fresh data
        self.guards.folder.set_aside(bag_path)  # a bag of an earlier, abandoned run of trial k
        wall, timing, summary, needed = self._drive(k, n, bag_path, usual_s)
        return self._outcome(k, wall, timing, summary, needed, bag_path)

    def _drive(self, k: int, n: int, bag_path: Path, usual_s: float
               ) -> tuple[float, Any, Any, dict[str, int]]:
        """Trial k with its bag open: returns the wall time to its data [s], the command
        timing (wall clock; else None), the closed bag's summary (None without recording)
        and the messages each once-per-trial topic of a whole bag holds
        (:func:`.bag_policy.trial_needs`).
        """
        from ilc_motion_common import topics
        control, recorder, supervisor = self.control, self.recorder, self.supervisor
        replayed: dict[str, int] = {}  # latched messages the recorder re-wrote at bag start
        needed: dict[str, int] = {}
        summary = None
        aborted = True  # until the trial's data and Δu_{k+1} are in
        try:
            if recorder is not None:
                with self.signals.uninterruptible():
                    self.guards.start_trial_bag(recorder, bag_path, k, control.next_attempt)
                    replayed = {t: recorder.bag_count(t)
                                for t in (topics.FEEDFORWARD, topics.LEARNER_STATUS)}
            t0 = time.monotonic()
            control.publish_start(k, n)
            self._on_event('trial_started', k)
            timeout = self.config.trial_timeout_s
            # The plant and the controller run the trial; the learner and the reference
            # server are not in the loop: if they die now, they are restarted after it.
            if not supervisor.await_trial_data(k, n, timeout, usual_s):
                supervisor.stalled(k, timeout)
            wall = control.trial_data_time[k] - t0
            self._on_event('trial_data', k)
            needed = trial_needs(n, replayed, control.trial_phase.get(k), self.pd_params,
                                 self.wall_clock)
            timing = supervisor.check_command_timing(k, timeout)
            self._check_applied(k)
            supervisor.await_feedforward(k + 1, timeout)
            aborted = False
            if recorder is not None:
                self._await_bag(n, needed)
        finally:
            if recorder is not None:
                with self.signals.uninterruptible():
                    summary = self.guards.close_trial_bag(recorder, bag_path, aborted)
        return wall, timing, summary, needed

    def _await_bag(self, n: int, needed: dict[str, int]) -> None:
        """Wait (``bag_drain_timeout_s``) until the recorder holds the whole trial; a
        shortfall is reported by the bag's count check after it is closed.
        """
        recorder, dt_ns = self.recorder, self.control.reference.dt_ns
        try:
            wait_until(lambda: RunGuards.disk_ok(recorder) and bag_holds_trial(
                           recorder, dt_ns, n, needed, self.wall_clock),
                       self.config.bag_drain_timeout_s, poll_s=0.005,
                       what='the recorder to hold the whole trial')
        except TimeoutError:
            pass  # reported by the count check

    def _outcome(self, k: int, wall: float, timing: Any, summary: Any,
                 needed: dict[str, int], bag_path: Path) -> TrialOutcome:
        """Trial k's figures (:func:`.trial_figures.trial_result`), its bag checked."""
        from ilc_motion_common import topics
        control = self.control
        n = control.reference.n
        signals = control.trial_data[k]
        phase = control.trial_phase.get(k, -1)
        control.forget_trials_before(k)
        r, y = signals['r'], signals['y']          # (n_joints, N)
        if r.shape[-1] != n:
            raise ExperimentError(f'trial {k}: trial data has {r.shape[-1]} samples, '
                                  f'reference {n}')
        start_error = start_error_row(k, r, y, control.reference.dt)
        bag = lost = None
        if summary is not None:
            complete, distinct, lost = check_bag(
                k, bag_path, summary, n, control.reference.dt_ns,
                self.recorder.resolve_topic_name, self.config.strict_bags, self.console,
                needed, self.wall_clock)
            bag = BagCounts(summary.count(topics.SLIDER_STATE),
                            summary.count(topics.SLIDER_COMMAND), complete, distinct,
                            sum(summary.unauthenticated.values()))
        return TrialOutcome(trial_result(k, r, y, control.joint_names, phase, wall, timing,
                                         bag), start_error, lost)
