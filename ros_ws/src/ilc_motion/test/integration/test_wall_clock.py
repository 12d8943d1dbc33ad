"""slider_sim in ``clock_mode: wall_clock`` under the orchestrator: short trials run end
to end, the bags hold each trial's command timing (on time + late + missing = N), and a
trial with forced misses (the controller paused with SIGSTOP mid-trial, SIGCONT after
the plant ran on for 70 % of the trial) is not learned from.

No timing is asserted (the machine is shared): the counts' sum, the bag's content and
the learner's decision are. Every wait is on an event with a deadline.

The forced-miss test runs at 100 Hz (dt 10 ms), not 500 Hz: its rerun must be learned,
so its commands must come on time without the pause. The state → command latency of two
Python nodes over DDS is about 1 ms (p50) on a 2-core VM, p99 up to ~10 ms with two CPU hogs beside
it: 2 ms deadlines are missed on a slower or loaded VM (CI once saw 839 of 1000 commands
late in the rerun); of 10 ms ones, 1-3 of 200 were.
"""
from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any, Callable

import pytest

pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion.orchestrator import ExperimentConfig, Orchestrator  # noqa: E402

DT_S = 2e-3
DURATION_S = 2.0
N = int(round(DURATION_S / DT_S))
#: The forced-miss test's sample time [s]: deadlines a 2-core VM meets with two CPU hogs beside it.
SLOW_DT_S = 10e-3
SLOW_N = int(round(DURATION_S / SLOW_DT_S))


def run_wall_clock(run_dir: Path, on_event: Callable | None = None, iterations: int = 1,
                   learner: dict[str, Any] | None = None,
                   trial_timeout_s: float = 30.0, max_trial_reruns: int = 0,
                   dt_s: float = DT_S) -> Orchestrator:
    from rich.console import Console
    config = ExperimentConfig(
        name='wall_clock', iterations=iterations, trial_timeout_s=trial_timeout_s,
        ready_timeout_s=30.0, design_check='off', strict_bags=True,
        max_trial_reruns=max_trial_reruns,
        shared={'dt_s': dt_s},
        nodes={'trajectory_server': {'profile': 'printer', 'duration_s': DURATION_S,
                                     'stroke_m': 0.1},
               'slider_sim': {'clock_mode': 'wall_clock', 'disturbance_start_s': 1.5},
               'ilc_learner': dict(learner or {})})
    orch = Orchestrator(config, run_dir=run_dir, console=Console(width=120, highlight=False),
                        on_event=on_event)
    orch.run()
    return orch


def test_wall_clock_trials_run_end_to_end_and_the_bags_hold_their_timing(
        tmp_path: Path) -> None:
    from ilc_controller.trial_store import TrialStore
    from ilc_motion.bags import read_command_timing, topic_counts
    run = tmp_path / 'run'
    # learn whatever the load does to the timing: this test is about the plumbing
    orch = run_wall_clock(run, learner={'max_command_miss_fraction': 1.0})
    assert [r.k for r in orch.results] == [0, 1]
    assert orch.incomplete_bags == [] and orch.aborted_bags == []
    for k in (0, 1):
        bag = run / 'bags' / f'trial_{k:04d}'
        timing = read_command_timing(bag)
        assert list(timing) == [k]
        t = timing[k]
        assert t.samples == N
        assert t.commands_on_time + t.commands_late + t.commands_missing == N
        assert t.latency_p50_s > 0.0 and t.latency_max_s >= t.latency_p99_s
        counts = topic_counts(bag)
        assert counts['/slider/command_timing'] == 2  # announcement + final counts
        assert counts['/slider/state'] >= N + 1  # the plant does not wait: every state
    latest = TrialStore(run / 'learner').latest()
    assert latest is not None and latest[0] == 1  # trials 0 and 1 were learned and stored


def test_a_trial_with_forced_misses_is_not_learned_from_and_runs_again(
        tmp_path: Path) -> None:
    from ilc_controller.trial_store import TrialStore
    from ilc_motion.bags import LEARNER_STATUS, open_bag, read_command_timing
    paused: dict[str, int] = {}
    pause_samples = int(0.7 * SLOW_N)   # the controller paused for 70 % of trial 0's samples

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event != 'trial_started' or paused:
            return
        group = orch.processes['pd_controller'].pid

        def states() -> int:
            return orch.recorder.bag_count('slider/state')
        # 5 distinct samples: command 0 came and the plant's clock runs (before it, the
        # plant only resends state 0, and a controller paused then would stop the trial)
        dt_ns = int(round(SLOW_DT_S * 1e9))
        wait_until(lambda: orch.recorder.bag_on_grid('slider/state', dt_ns, SLOW_N) >= 5,
                   15.0, poll_s=0.002, what='5 states of trial 0')
        os.killpg(group, signal.SIGSTOP)
        try:
            paused['at'] = states()
            wait_until(lambda: states() >= paused['at'] + pause_samples, 15.0, poll_s=0.002,
                       what='the plant running on without the controller')
        finally:
            os.killpg(group, signal.SIGCONT)

    run = tmp_path / 'run'
    # threshold 50 %: the paused run of trial 0 (>= 70 % missing or late, counted below)
    # is refused, the trials without a pause are learned at this machine's timing
    orch = run_wall_clock(run, on_event, learner={'max_command_miss_fraction': 0.5},
                          max_trial_reruns=1, dt_s=SLOW_DT_S)
    assert paused
    assert [r.k for r in orch.results] == [0, 1]
    assert orch.trial_reruns == {0: 1}
    assert any(e['event'] == 'trial_timing_refused' for e in orch.events)
    bag = run / 'bags' / 'trial_0000_aborted'
    t = read_command_timing(bag)[0]
    assert t.commands_on_time + t.commands_late + t.commands_missing == SLOW_N
    assert t.commands_late + t.commands_missing > SLOW_N // 2
    events = [msg.event for _, msg in open_bag(bag, [LEARNER_STATUS]).messages(LEARNER_STATUS)]
    assert 'rejected_timing_trial_0' in events
    log = (run / 'logs' / 'ilc_learner.log').read_text(errors='replace')
    assert 'trial data 0 rejected: wall-clock command timing' in log
    # the rerun of trial 0 and trial 1 were learned and stored; the summary has their timing
    assert TrialStore(run / 'learner').latest()[0] == 1
    rerun = read_command_timing(run / 'bags' / 'trial_0000')[0]
    assert rerun.miss_fraction <= 0.5
    assert orch.results[0].commands_late == rerun.commands_late
    assert orch.results[0].latency_p99_s == rerun.latency_p99_s
