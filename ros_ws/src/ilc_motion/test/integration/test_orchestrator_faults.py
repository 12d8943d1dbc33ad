"""Orchestrator-level faults: nodes die, the orchestrator is interrupted, two runs at once.

Faults are injected at exact protocol points through the orchestrator's ``on_event``
hook (``trial_started``, ``trial_data``, ``trial_done``), so no test depends on a
fixed sleep: every wait is on an event with a deadline. Trials are 1 s (N = 1000)
so each test stays well under a minute. The lockstep simulation is deterministic:
an interrupted run must end with exactly the Δu of an uninterrupted one.

Bags are read with ``mcap`` + ``mcap_ros2`` (third-party readers), not the
project's own reader.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion.orchestrator import ExperimentConfig, Orchestrator  # noqa: E402
from test_experiment import _decoded, _mcap_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
DT_S = 1e-3
DURATION_S = 1.0
N = int(round(DURATION_S / DT_S))
ITERATIONS = 4  # trials 0..4
NOTICE_S = 2.0  # deadline for the orchestrator to notice a dead node [s]


def experiment(stroke_m: float = 0.1, iterations: int = ITERATIONS,
               name: str = 'faults', **settings: Any) -> dict[str, Any]:
    """A short experiment: 1 s printer reference, 2 N disturbance from 0.7 s;
    ``settings`` override experiment keys (e.g. ``trial_timeout_s``).
    """
    return {**{
        'name': name, 'iterations': iterations, 'tolerance_m': 0.0,
        'trial_timeout_s': 20.0, 'ready_timeout_s': 30.0, 'design_check': 'off',
        'restart_timeout_s': 20.0, 'strict_bags': True,
        'shared': {'dt_s': DT_S},
        'nodes': {
            'trajectory_server': {'profile': 'printer',
                                  'duration_s': DURATION_S, 'stroke_m': stroke_m},
            'slider_sim': {'disturbance_force_n': 2.0, 'disturbance_start_s': 0.7},
        },
    }, **settings}


def run_in_process(run_dir: Path, on_event: Callable | None = None,
                   **changes: Any) -> Orchestrator:
    from rich.console import Console
    raw = experiment(**changes)
    nodes = raw.pop('nodes')
    config = ExperimentConfig(**raw, nodes=nodes)
    orch = Orchestrator(config, run_dir=run_dir, console=Console(width=120, highlight=False),
                        on_event=on_event)
    orch.run()
    return orch


def final_delta_u(run_dir: Path) -> tuple[int, np.ndarray]:
    from ilc_controller.trial_store import TrialStore
    latest = TrialStore(run_dir / 'learner').latest()
    assert latest is not None
    return latest


def learned_counts(run_dir: Path) -> dict[int, int]:
    """How often the learner logged 'learned trial k' (over all its restarts)."""
    text = (run_dir / 'logs' / 'ilc_learner.log').read_text(errors='replace')
    counts: dict[int, int] = {}
    for m in re.finditer(r'learned trial (\d+):', text):
        counts[int(m.group(1))] = counts.get(int(m.group(1)), 0) + 1
    return counts


def summary(run_dir: Path) -> dict[str, Any]:
    return json.loads((run_dir / 'summary.json').read_text())


def _stamps(messages: list) -> set[int]:
    return {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in messages}


def assert_bag_complete(bag: Path, k: int, exact: bool = True) -> None:
    """States 0..N and commands 0..N−1 all in the bag; ``exact``: nothing more (no
    state or command of another stamp, no foreign command). A command repeated with
    the same values is the controller's answer to a resent state (the plant resends a
    state whose command is late, e.g. on a loaded machine) and is allowed.
    """
    mcap = _mcap_file(bag)
    states = _stamps(_decoded(mcap, '/slider/state'))
    assert {n * 1_000_000 for n in range(N + 1)} <= states, f'{bag}: states missing'
    assert len(states) == N + 1 or not exact, f'{bag}: {len(states)} distinct states'
    commands = _decoded(mcap, '/slider/command')
    assert {n * 1_000_000 for n in range(N)} <= _stamps(commands), f'{bag}: commands missing'
    assert len(_stamps(commands)) == N or not exact, f'{bag}: {len(commands)} commands'
    efforts: dict[int, list[float]] = {}
    for m in commands:   # a repeated stamp: the same command again, never another one
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert efforts.setdefault(stamp, list(m.effort)) == list(m.effort) or not exact, \
            f'{bag}: two different commands at {stamp} ns'
    data = _decoded(mcap, '/ilc/trial_data')
    assert [m.trial for m in data] == [k]


def assert_same_learning_as_baseline(run_dir: Path, baseline: Path,
                                     exact_bags: bool = True) -> None:
    """Each trial stored once, learned once, and the final Δu of the uninterrupted run;
    every bag complete (``exact_bags``: and nothing more, see assert_bag_complete).
    """
    assert sorted(p.name for p in (run_dir / 'learner').glob('trial_*.npz')) == \
        [f'trial_{k:04d}.npz' for k in range(ITERATIONS + 1)]
    assert learned_counts(run_dir) == dict.fromkeys(range(ITERATIONS + 1), 1)
    k, du = final_delta_u(run_dir)
    k0, du0 = final_delta_u(baseline)
    assert k == k0 == ITERATIONS
    assert np.max(np.abs(du)) > 0.01  # something was learned
    np.testing.assert_allclose(du, du0, rtol=0.0, atol=1e-12)
    rows, rows0 = summary(run_dir)['trials'], summary(baseline)['trials']
    assert [r['k'] for r in rows] == list(range(ITERATIONS + 1))
    assert [r['phase'] for r in rows] == [r['phase'] for r in rows0]
    for row, row0 in zip(rows, rows0):
        assert row['max_abs_error_m'] == pytest.approx(row0['max_abs_error_m'], rel=1e-12)
        assert row['bag_complete'] is True
    for k in range(ITERATIONS + 1):
        assert_bag_complete(run_dir / 'bags' / f'trial_{k:04d}', k, exact_bags)


@pytest.fixture(scope='module')
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted run every faulty run is compared with."""
    run = tmp_path_factory.mktemp('baseline') / 'run'
    orch = run_in_process(run)
    assert not orch.events and not orch.incomplete_bags
    return run


def died_event(orch: Orchestrator, node: str) -> dict[str, Any]:
    events = [e for e in orch.events if e['event'] == 'node_died' and e['node'] == node]
    assert len(events) == 1, orch.events
    return events[0]


# -- 1. the learner is killed ------------------------------------------------------------

def test_learner_killed_while_idle_resumes_without_losing_a_trial(
        baseline: Path, tmp_path: Path) -> None:
    """SIGKILL the learner between trials (after trial 1, Δu_2 published): restarted
    with the same storage_dir, it republishes Δu_2 from its store; trial 2 goes on.
    """
    killed: dict[str, float] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_done' and k == 1:
            orch.processes['ilc_learner'].kill()
            killed['t'] = time.monotonic()

    orch = run_in_process(tmp_path / 'run', on_event)
    died = died_event(orch, 'ilc_learner')
    assert died['monotonic_s'] - killed['t'] < NOTICE_S
    resumed = [e for e in orch.events if e['event'] == 'learner_resumed']
    assert len(resumed) == 1 and resumed[0]['detail'].endswith('next trial 2')
    assert not orch.aborted_bags
    assert orch.restarts == {'ilc_learner': 1}
    params = yaml.safe_load((tmp_path / 'run' / 'logs' / 'ilc_learner.overrides.yaml')
                            .read_text())['/**']['ros__parameters']
    assert params['resume'] is True
    assert params['storage_dir'] == str((tmp_path / 'run' / 'learner').resolve())
    assert_same_learning_as_baseline(tmp_path / 'run', baseline)


def test_learner_killed_with_trial_data_unlearned(baseline: Path, tmp_path: Path) -> None:
    """The learner is frozen (SIGSTOP) when trial 2 starts and SIGKILLed once trial 2's
    data is published: that trial was never stored. The restarted learner resumes at
    trial 2 and either learns the latched trial data or trial 2 runs again; in both
    cases trial 2 is learned exactly once and the result equals the baseline.
    """
    killed: dict[str, float] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if k != 2 or 'ilc_learner' in orch.restarts:
            return
        if event == 'trial_started':
            os.killpg(orch.processes['ilc_learner'].pid, signal.SIGSTOP)
        elif event == 'trial_data':
            orch.processes['ilc_learner'].kill()
            killed['t'] = time.monotonic()

    orch = run_in_process(tmp_path / 'run', on_event)
    died = died_event(orch, 'ilc_learner')
    assert died['monotonic_s'] - killed['t'] < NOTICE_S and died['trial'] == 2
    rerun = [e for e in orch.events if e['event'] == 'trial_rerun']
    # rerun iff the restarted learner missed the latched trial data 2
    assert orch.aborted_bags == (['bags/trial_0002_aborted'] if rerun else [])
    assert_same_learning_as_baseline(tmp_path / 'run', baseline)


# -- 2. the plant is killed mid-trial -----------------------------------------------------

def test_plant_killed_mid_trial_aborts_the_bag_and_reruns_the_trial(
        baseline: Path, tmp_path: Path) -> None:
    killed: dict[str, Any] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 2 and not killed:
            wait_until(lambda: orch.recorder.bag_count('slider/state') >= N // 2, 15.0,
                       poll_s=0.002, what='half of trial 2')
            orch.processes['slider_sim'].kill()
            killed['t'] = time.monotonic()

    run = tmp_path / 'run'
    orch = run_in_process(run, on_event)
    died = died_event(orch, 'slider_sim')
    assert died['monotonic_s'] - killed['t'] < NOTICE_S and died['trial'] == 2
    assert orch.restarts == {'slider_sim': 1}
    assert orch.aborted_bags == ['bags/trial_0002_aborted']
    # The aborted bag is a readable bag with part of the trial and no trial data.
    aborted = _mcap_file(run / 'bags' / 'trial_0002_aborted')
    states = _decoded(aborted, '/slider/state')
    assert N // 2 <= len(states) < N + 1
    assert _decoded(aborted, '/ilc/trial_data') == []
    assert [m.trial for m in _decoded(aborted, '/trial/start')] == [2]
    assert (run / 'bags' / 'trial_0002_aborted' / 'metadata.yaml').is_file()
    # The controller published trial data 2 once only (the full rerun), never the
    # partial trial: the learner learned trial 2 exactly once, from the rerun.
    pd_log = (run / 'logs' / 'pd_controller.log').read_text(errors='replace')
    assert pd_log.count('trial 2 done') == 1
    assert 'abandoned' in pd_log  # the controller dropped the partial trial 2
    # the restarted plant may resend state 0 and get command 0 twice: a duplicate
    assert_same_learning_as_baseline(run, baseline, exact_bags=False)


# -- 3. SIGINT / SIGTERM to the orchestrator ------------------------------------------------

def _start_cli(run: Path, config: dict[str, Any], tmp_path: Path,
               name: str = 'cli') -> subprocess.Popen:
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(config))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.pop('ROS_STATIC_PEERS', None)
    return subprocess.Popen(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--config', str(path),
         '--run-dir', str(run)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)


def _pid_gone(pid: int) -> bool:
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except FileNotFoundError:
        return True
    return 'State:\tZ' in status


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_interrupted_orchestrator_stops_every_node_and_closes_every_bag(
        tmp_path: Path, signum: int) -> None:
    run = tmp_path / 'run'
    proc = _start_cli(run, experiment(iterations=50), tmp_path)
    try:
        # interrupt once trial 1 is in the summary: trial 2 is about to run or running
        def trials_done() -> int:
            try:
                return len(summary(run)['trials'])
            except (OSError, ValueError, KeyError):
                return 0
        wait_until(lambda: trials_done() >= 2 or proc.poll() is not None, 60.0,
                   poll_s=0.01, what='trial 1 in the summary')
        assert proc.poll() is None, proc.communicate()[0]
        pids = json.loads((run / 'processes.json').read_text())['nodes']
        assert set(pids) == {'trajectory_server', 'slider_sim', 'pd_controller',
                             'ilc_learner'}
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, out
    assert 'interrupted' in out
    for name, pid in pids.items():
        assert _pid_gone(pid), f'{name} (pid {pid}) still running'
    bags = sorted(p for p in (run / 'bags').iterdir() if p.is_dir())
    assert len(bags) >= 2
    from mcap.reader import make_reader
    for bag in bags:
        assert (bag / 'metadata.yaml').is_file(), bag
        mcap = _mcap_file(bag)
        with open(mcap, 'rb') as handle:
            assert make_reader(handle).get_summary() is not None, bag
        assert _decoded(mcap, '/reference'), bag
        if not bag.name.endswith('_aborted'):
            assert_bag_complete(bag, int(bag.name.split('_')[1]))
    rows = summary(run)['trials']
    assert [r['k'] for r in rows] == list(range(len(rows))) and len(rows) >= 2


# -- 4. two experiments at once ----------------------------------------------------------------

def _closed_loop_figures(stroke_m: float, iterations: int) -> list[float]:
    """max|e| per trial of the same experiment in pure numpy."""
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.laws.pd_type import PDTypeLaw
    from ilc_controller.metrics import trial_metrics
    from ilc_controller.pd import PDController
    from ilc_model.disturbance import Disturbance
    from ilc_model.slider import LinearFrictionPlant
    from ilc_model.simulation import SliderSimulation
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=DT_S, duration_s=DURATION_S, stroke_m=stroke_m)
    sim = SliderSimulation(LinearFrictionPlant.rigid(), DT_S,
                           disturbance=Disturbance(2.0, 0.7))
    pd, ilc = PDController(207.8, 4.1), PDTypeLaw(ILCSettings(), DT_S)
    du, peaks = np.zeros(ref.n), []
    for k in range(iterations + 1):
        trial = simulate_closed_loop(sim, ref, pd, du, trial=k)
        peaks.append(trial_metrics(trial['r'], trial['y']).max_abs_error_m)
        du = ilc.update(du, trial)
    return peaks


def test_two_experiments_at_once_do_not_see_each_other(baseline: Path,
                                                       tmp_path: Path) -> None:
    iterations = 2
    strokes = {'a': 0.1, 'b': 0.05}
    runs = {name: tmp_path / name for name in strokes}
    procs = {name: _start_cli(runs[name], experiment(stroke, iterations, name), tmp_path,
                              name) for name, stroke in strokes.items()}
    outs = {}
    try:
        for name, proc in procs.items():
            outs[name] = proc.communicate(timeout=120)[0]
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    for name, proc in procs.items():
        assert proc.returncode == 0, outs[name]
    domains = {name: yaml.safe_load((run / 'params.yaml').read_text())['domain_id']
               for name, run in runs.items()}
    assert domains['a'] != domains['b']
    from trajectory_server.profiles import printer_profile
    for name, run in runs.items():
        rows = summary(run)['trials']
        expected = _closed_loop_figures(strokes[name], iterations)
        np.testing.assert_allclose([r['max_abs_error_m'] for r in rows], expected, rtol=1e-9)
        own = printer_profile(dt=DT_S, duration_s=DURATION_S, stroke_m=strokes[name]).position
        for k in range(iterations + 1):
            bag = run / 'bags' / f'trial_{k:04d}'
            assert_bag_complete(bag, k)  # exactly N + 1 states, N commands: nothing foreign
            mcap = _mcap_file(bag)
            refs = _decoded(mcap, '/reference')
            assert refs
            for ref in refs:
                np.testing.assert_allclose([p.positions[0] for p in ref.points], own,
                                           rtol=0, atol=1e-15)
            assert [m.trial for m in _decoded(mcap, '/trial/start')] == [k]
    # run a (same config as the baseline, run alone) has the baseline's figures exactly
    base = summary(baseline)['trials'][:iterations + 1]
    assert [r['max_abs_error_m'] for r in summary(runs['a'])['trials']] == \
        [r['max_abs_error_m'] for r in base]
