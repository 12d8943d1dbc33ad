#!/usr/bin/env python3
"""Benchmarks of the lockstep loop (run on demand: ``make bench``; figures printed).

1. bare rclpy ping-pong between two processes (EventsExecutor, sensor_msgs/JointState,
   10,000 round trips): round trips/s — the ceiling for a lockstep step;
1b. the same ping-pong between two nodes in one process on one EventsExecutor (best
   of ``--repeats``): the ceiling for the composed lockstep host;
2. the lockstep closed loop: slider_sim + pd_controller (started by the launcher) run
   one 10 s trial at 1 kHz: wall time and steps/s (this process serves the reference
   and a zero Δu, as trajectory_server and ilc_learner would);
2b. pd_controller's state callback alone, in one process without transport (the node
   object fed 10,000 serialized JointState messages directly, as its raw subscription
   takes them; the command publish included, no subscriber): best µs per sample over
   4 PD / ILC trials, and one LFFC trial;
3. recording overhead: the same trial with the BagRecorder in this process (composed:
   fed by lockstep_host's record tap, the way the orchestrator records composed runs),
   ``--pairs`` pairs of one plain and one recorded trial in alternating order (a new
   recorder for each recorded trial, its replay taken first): the best of each side,
   and the overhead as the median of the pairs' ratios with a 95 % bootstrap interval;
2c./3c. the same two with slider_sim + pd_controller composed in one process
   (ilc_composition lockstep_host), then the lines
   ``composed lockstep/in-process ping-pong ratio: X.XX`` (composed steps/s over
   in-process round trips/s) and ``composed/separate lockstep speed-up: X.XX``;
4. ILC update time against the trial length N = 10^3 .. 10^6
   (``ilc_controller.ilc.pd_type_update``, without and with a zero-phase Q-filter):
   µs per update and µs per sample (flat = linear growth);
   and the other learning laws (``ilc_controller.laws``: norm-optimal with the LTI and
   the LTV model, gradient, inverse) at the same N, then the lines
   ``norm-optimal update N=10000: X ms`` and ``norm-optimal LTV update N=10000: X ms``;
5. analysis time: ``scripts/build_report.py``'s ``main`` on a run folder of 50
   synthetic trial bags (``ilc_motion.synthetic.write_trial_bag``, 2 s trials), with
   its default workers (one per CPU) and, as the baseline of the same run, ``--workers 1``;
5b. numeric hot paths (best of 3): one plant step (``SliderSimulation.step``, rigid
   and flexible model, with the repeating step force alone and with a varying
   disturbance, µs/step), one MRAS LFFC sample (feed-forward + adaptation,
   µs/sample), and the default design check (``analyze_convergence`` of the printer
   reference, rigid and flexible plant, the default ILC settings, s);
6. last line: ``lockstep/ping-pong ratio: X.XX`` (steps/s over round trips/s).

4, 5 and 5b need no ROS graph and run first; ``--only-offline`` runs just them.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from ilc_motion.launcher import (DomainLease, NodeProcess, NodeSpec,
                                 package_prefix, ros_environment, wait_until)

ROOT = Path(__file__).resolve().parents[1]


# -- 1. ping-pong ------------------------------------------------------------------------

def _pingpong_role(role: str, round_trips: int) -> None:
    """Child process: ``pong`` echoes ``ping`` -> ``pong``; ``ping`` times the round trips
    and prints ``round_trips_per_s <value>``; ``inproc`` is ``ping`` with the pong side
    as a second node of this process, on the same executor.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('bench_ping' if role == 'inproc' else f'bench_{role}')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    executor = EventsExecutor()
    executor.add_node(node)
    if role == 'inproc':
        pong = rclpy.create_node('bench_pong')
        echo = pong.create_publisher(JointState, 'pong', qos)
        pong.create_subscription(JointState, 'ping', echo.publish, qos)
        executor.add_node(pong)
    if role == 'pong':
        pub = node.create_publisher(JointState, 'pong', qos)
        node.create_subscription(JointState, 'ping', pub.publish, qos)
        from rclpy.executors import ExternalShutdownException
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass  # the parent's SIGINT: rclpy's handler shuts the context down
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        return
    pub = node.create_publisher(JointState, 'ping', qos)
    msg = JointState(name=['slider'], position=[0.0], velocity=[0.0], effort=[0.0])
    state = {'count': 0, 't_end': 0.0}
    done = threading.Event()

    def on_pong(reply: JointState) -> None:
        state['count'] += 1
        if state['count'] >= round_trips:
            state['t_end'] = time.perf_counter()
            done.set()
            return
        msg.header.stamp.nanosec = state['count']
        pub.publish(msg)

    sub = node.create_subscription(JointState, 'pong', on_pong, qos)
    deadline = time.monotonic() + 30.0
    while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and \
            time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    if role == 'ping':
        time.sleep(0.5)  # let the pong side's own discovery settle too
    t0 = time.perf_counter()
    pub.publish(msg)
    while not done.is_set() and time.monotonic() < deadline + 60.0:
        executor.spin_once(timeout_sec=0.5)
    rate = state['count'] / (state['t_end'] - t0) if done.is_set() else 0.0
    print(f'round_trips_per_s {rate:.1f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_pingpong(domain_id: int, round_trips: int) -> float:
    """Round trips/s between two processes."""
    env = ros_environment(domain_id)
    me = [sys.executable, str(Path(__file__).resolve())]
    pong = subprocess.Popen(me + ['--role', 'pong'], env=env, start_new_session=True)
    try:
        out = subprocess.run(me + ['--role', 'ping', '--round-trips', str(round_trips)],
                             env=env, capture_output=True, text=True, timeout=120)
    finally:
        pong.send_signal(2)
        try:
            pong.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pong.kill()
    for line in out.stdout.splitlines():
        if line.startswith('round_trips_per_s'):
            return float(line.split()[1])
    raise RuntimeError(f'ping-pong failed:\n{out.stdout}\n{out.stderr}')


# -- 1b. in-process ping-pong ----------------------------------------------------------------

def bench_inprocess_pingpong(domain_id: int, round_trips: int) -> float:
    """Round trips/s between two nodes in one process, on one EventsExecutor (the
    same messages, QoS and loop as :func:`bench_pingpong`).
    """
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--role', 'inproc',
                          '--round-trips', str(round_trips)],
                         env=ros_environment(domain_id), capture_output=True, text=True,
                         timeout=120)
    for line in out.stdout.splitlines():
        if line.startswith('round_trips_per_s') and float(line.split()[1]) > 0:
            return float(line.split()[1])
    raise RuntimeError(f'in-process ping-pong failed:\n{out.stdout}\n{out.stderr}')


# -- 2b. pd_controller's state callback ------------------------------------------------------

def _callback_role(duration_s: float) -> None:
    """Child process: time ``PDControllerNode._on_state`` on prepared messages; prints
    ``callback_us <PD/ILC best> <LFFC>`` [µs per sample].
    """
    import numpy as np
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ilc_controller.pd_controller_node import PDControllerNode
    from ilc_motion.experiment import trial_phase
    from ilc_motion_common.graph_guard import trial_start_msg
    from ilc_motion_common.messages import feedforward_message
    from ilc_motion_common.reference_msg import reference_to_msg
    from trajectory_server.profiles import printer_profile
    rclpy.init()
    node = PDControllerNode()
    ref = printer_profile(dt=1e-3, duration_s=duration_s)
    node._on_reference(reference_to_msg(ref.dt, ref.position, ref.velocity, ref.acceleration))
    noise = 1e-4 * np.random.default_rng(0).standard_normal(ref.n)
    msgs = []
    for n in range(ref.n):
        msg = JointState(name=['slider'], position=[float(ref.position[n] + noise[n])],
                         velocity=[float(ref.velocity[n])], effort=[0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * 1_000_000, 1_000_000_000)
        msgs.append(serialize_message(msg))   # the node's subscription takes them raw
    per_sample = []
    for k in range(6):  # trial 0 PD, 1 LFFC, 2.. ILC
        node._on_feedforward(feedforward_message(k, np.full(ref.n, 0.01)))
        node._on_trial_start(trial_start_msg(k, k + 1, phase=trial_phase(k, lffc_trials=1)))
        callback = node._on_state
        t0 = time.perf_counter()
        for msg in msgs:
            callback(msg)
        per_sample.append((time.perf_counter() - t0) / ref.n * 1e6)
    pd_ilc = min(per_sample[:1] + per_sample[2:])
    print(f'callback_us {pd_ilc:.3f} {per_sample[1]:.3f}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def bench_state_callback(domain_id: int, duration_s: float) -> tuple[float, float]:
    """Return (PD / ILC, LFFC) µs per sample of pd_controller's state callback."""
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--role', 'callback',
                          '--duration', str(duration_s)],
                         env=ros_environment(domain_id), capture_output=True, text=True,
                         timeout=300)
    for line in out.stdout.splitlines():
        if line.startswith('callback_us'):
            _, pd_ilc, lffc = line.split()
            return float(pd_ilc), float(lffc)
    raise RuntimeError(f'state callback benchmark failed:\n{out.stdout}\n{out.stderr}')


# -- 2./3. lockstep trial ---------------------------------------------------------------------

#: How long a new recorder must get no sample before the replay of the writers' latched
#: history counts as taken [s]: longer than Fast DDS's default heartbeat period (3 s).
#: With 2 s, the first recorded bag of one run held the 20,000 samples of the two trials
#: before it (the replay may come only with the writer's next heartbeat: not confirmed).
REPLAY_QUIET_S = 4.0


class _Bench:
    """This process's side of the lockstep benchmark: reference, Δu, trial start, all
    tagged with ``key`` (the graph key the nodes were given, as in a run).
    """

    def __init__(self, domain_id: int, duration_s: float, dt: float, key: Any) -> None:
        import numpy as np
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from ilc_interfaces.msg import Feedforward, TrialData, TrialStart
        from trajectory_msgs.msg import JointTrajectory

        from ilc_motion.executor_thread import ExecutorThread, make_executor
        from ilc_motion_common import qos, topics
        from ilc_motion_common.graph_guard import trial_start_msg
        from ilc_motion_common.messages import feedforward_message
        from ilc_motion_common.reference_msg import reference_to_msg
        from trajectory_server.profiles import printer_profile
        self.np, self.rclpy = np, rclpy
        self.key = key
        self._ff_msg = feedforward_message
        self._start_msg = trial_start_msg
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bench_orchestrator', context=self.context)
        ref = printer_profile(dt=dt, duration_s=duration_s)
        self.n, self.dt = ref.n, dt
        self.ref_pub = self.node.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
        self.ref_pub.publish(reference_to_msg(dt, ref.position, ref.velocity, ref.acceleration,
                                              key=key))
        self.ff_pub = self.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
        self.start_pub = self.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
        self.done: dict[int, float] = {}

        def on_trial(msg: TrialData) -> None:
            self.done[msg.trial] = time.perf_counter()
        self.node.create_subscription(TrialData, topics.TRIAL_DATA, on_trial,
                                      qos.LATCHED)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.spinner = ExecutorThread(self.executor).start()
        self.recorder = None

    def _spin(self, *nodes) -> None:
        """Spin ``nodes`` on a new executor thread (the old one stopped)."""
        from ilc_motion.executor_thread import ExecutorThread, make_executor
        self.executor = make_executor(self.context)
        for node in nodes:
            self.executor.add_node(node)
        self.spinner = ExecutorThread(self.executor).start()

    def add_recorder(self, batched: tuple[str, ...] = ()) -> None:
        """Add the BagRecorder (``batched``: the topics it gets from lockstep_host's
        record tap, composed mode) and wait until it has matched the stream writers and
        taken what their latched histories replay to a new reader, so that replay does not
        fall into the trial timed next: until :data:`REPLAY_QUIET_S` pass without a new
        sample (the replay may start only with a writer's next heartbeat).
        """
        from ilc_motion.experiment import TOPIC_PRODUCERS
        from ilc_motion.recorder import BagRecorder
        self.spinner.stop()
        self.recorder = BagRecorder(context=self.context, batched=batched, graph_key=self.key,
                                    producers=TOPIC_PRODUCERS)
        self._spin(self.node, self.recorder)
        rec = self.recorder
        wait_until(lambda: self.start_pub.get_subscription_count() >= 3
                   and rec.matched_publishers('slider/state') >= 1
                   and rec.matched_publishers('slider/command') >= 1, 30.0,
                   what='recorder matched')
        seen = {'count': -1, 'since': time.monotonic()}

        def quiet() -> bool:
            count = rec.received('slider/state') + rec.received('slider/command')
            if count != seen['count']:
                seen['count'], seen['since'] = count, time.monotonic()
            return time.monotonic() - seen['since'] >= REPLAY_QUIET_S
        wait_until(quiet, 60.0, poll_s=0.05, what='the replay to the new recorder taken')

    def remove_recorder(self) -> None:
        """Destroy the BagRecorder (its subscriptions leave the graph)."""
        self.spinner.stop()
        self.recorder.destroy_node()
        self.recorder = None
        self._spin(self.node)
        wait_until(lambda: self.start_pub.get_subscription_count() == 2, 30.0,
                   what='recorder gone')

    def trial(self, k: int, bag: Path | None = None) -> float:
        """Run trial k (zero Δu); returns its wall time [s]."""
        self.ff_pub.publish(self._ff_msg(k, self.np.zeros(self.n), key=self.key))
        time.sleep(0.3)  # Δu_k reaches pd_controller (latched) before the start
        if bag is not None and self.recorder is not None:
            self.recorder.start_bag(bag)
        t0 = time.perf_counter()
        self.start_pub.publish(self._start_msg(k, k + 1, self.n, key=self.key))
        wait_until(lambda: k in self.done, 120.0, poll_s=0.001, what=f'trial data {k}')
        wall = self.done[k] - t0
        if self.recorder is not None and bag is not None:
            dt_ns = int(round(self.dt * 1e9))
            rec = self.recorder
            try:
                wait_until(lambda: rec.bag_on_grid('slider/state', dt_ns, self.n + 1) > self.n
                           and rec.bag_on_grid('slider/command', dt_ns, self.n) >= self.n,
                           30.0, what='recorder drained')
            except TimeoutError:
                pass  # printed below: the samples the bag lacks
            summary = rec.close_bag()
            print(f'  recorded: {summary.count("slider/state")} states, '
                  f'{summary.count("slider/command")} commands'
                  + ''.join(f' (LOST {lost} {what})' for lost, what in self.lost(summary) if lost)
                  + ''.join(f' (DDS reported {lost} lost on {topic})'
                            for topic, lost in summary.messages_lost.items() if lost)
                  + ''.join(f" ({count} {topic} without the graph key's tag kept out)"
                            for topic, count in summary.unauthenticated.items())
                  + (f'; errors {summary.errors}' if summary.errors else ''))
        return wall

    def lost(self, summary) -> list[tuple[int, str]]:
        """(missing, what) of a bag: states 0..N and commands 0..N−1 not on its grid."""
        from ilc_motion.bag_rules import count_on_grid
        dt_ns = int(round(self.dt * 1e9))
        sets = summary.stamp_sets
        return [(self.n + 1 - count_on_grid(sets.get('/slider/state', set()), dt_ns,
                                            self.n + 1), 'states'),
                (self.n - count_on_grid(sets.get('/slider/command', set()), dt_ns, self.n),
                 'commands')]

    def close(self) -> None:
        self.spinner.stop()
        if self.recorder is not None:
            self.recorder.destroy_node()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def bench_lockstep(domain_id: int, work: Path, duration_s: float, dt: float,
                   pairs: int, composed: bool = False) -> dict[str, list[float]]:
    """Wall times [s] of lockstep trials without and with the recorder; ``composed``:
    slider_sim and pd_controller in one process (ilc_composition lockstep_host).

    ``pairs`` pairs of one plain and one recorded trial, in the order plain-recorded,
    recorded-plain, plain-recorded, ... (a VM whose speed drifts within the minute then
    biases neither side); a new recorder is added before each recorded trial (its replay
    taken first, :meth:`_Bench.add_recorder`) and removed after it, so each plain trial
    runs with no recorder on the graph. ``out['plain'][i]`` and ``out['recorded'][i]``
    are pair i. The nodes, the trial messages and the recorder use a graph key, as in a
    run (the nodes tag and check every sample; the recorder checks every tag).
    """
    from ilc_motion_common.graph_auth import KEY_PARAMETER, create_key_file
    key_file = work / f'graph{"_composed" if composed else ""}.key'
    key = create_key_file(key_file)
    keyed = {KEY_PARAMETER: str(key_file)}
    specs = [NodeSpec('slider_sim', 'slider_sim', 'slider_sim', params_files=[
                 package_prefix('slider_sim') / 'share/slider_sim/config/slider_sim.yaml'],
                 parameters={'dt_s': dt, **keyed}),
             NodeSpec('ilc_controller', 'pd_controller', 'pd_controller', params_files=[
                 package_prefix('ilc_controller') / 'share/ilc_controller/config/'
                 'pd_controller.yaml'], parameters=keyed)]
    if composed:
        specs = _composed_specs(specs, dt, keyed)
    procs = [NodeProcess(spec, domain_id, work / 'logs').start() for spec in specs]
    bench = None
    try:
        bench = _Bench(domain_id, duration_s, dt, key)
        wait_until(lambda: bench.start_pub.get_subscription_count() >= 2
                   and bench.ref_pub.get_subscription_count() >= 1, 60.0,
                   what='slider_sim and pd_controller matched')
        from ilc_motion.composed import batched_topics
        batched = batched_topics(composed)
        out: dict[str, list[float]] = {'plain': [], 'recorded': []}
        k = 0
        bench.trial(k)  # warm-up (first-state resend, caches)
        for i in range(pairs):
            for kind in (('plain', 'recorded') if i % 2 == 0 else ('recorded', 'plain')):
                k += 1
                if kind == 'plain':
                    out['plain'].append(bench.trial(k))
                    continue
                bench.add_recorder(batched)
                out['recorded'].append(bench.trial(k, bag=work / f'bag_{k:04d}'))
                bench.remove_recorder()
        return out
    finally:
        if bench is not None:
            bench.close()
        for proc in procs:
            proc.stop()


def _composed_specs(specs: list[NodeSpec], dt: float, keyed: dict[str, str]
                    ) -> list[NodeSpec]:
    """The lockstep pair as one lockstep_host process, each node with the effective
    parameters of its separate spec (package defaults + overrides, ``keyed``: the graph
    key's parameter).
    """
    from ilc_motion.composed import compose_specs
    from ilc_motion.orchestrator import load_node_defaults
    effective = {'slider_sim': {**load_node_defaults('slider_sim', 'slider_sim'), 'dt_s': dt,
                                **keyed},
                 'pd_controller': {**load_node_defaults('pd_controller', 'ilc_controller'),
                                   **keyed}}
    return compose_specs(specs, effective)


def paired_overhead(walls: dict[str, list[float]], resamples: int = 10_000,
                    seed: int = 0) -> tuple[float, float, float]:
    """The recording overhead of paired trials: the median of recorded/plain − 1 over
    the pairs, and its 95 % bootstrap interval (``resamples`` resamplings of the pairs,
    a fixed seed: the same walls give the same figures) [fractions, +0.1 = 10 % slower].
    """
    import numpy as np
    ratios = np.asarray(walls['recorded']) / np.asarray(walls['plain'])
    rng = np.random.default_rng(seed)
    medians = np.median(rng.choice(ratios, size=(resamples, ratios.size)), axis=1)
    low, high = np.percentile(medians, [2.5, 97.5])
    return float(np.median(ratios)) - 1, float(low) - 1, float(high) - 1


def print_lockstep(prefix: str, title: str, walls: dict[str, list[float]], n: int) -> None:
    """The lockstep trial's two lines: plain and recorded walls (pair by pair), the best
    of each, and the recording overhead of the pairs (:func:`paired_overhead`).
    """
    plain, rec = min(walls['plain']), min(walls['recorded'])
    overhead, low, high = paired_overhead(walls)
    slower = sum(r > p for p, r in zip(walls['plain'], walls['recorded']))
    print(f'{prefix}lockstep trial ({title}): wall '
          + ', '.join(f'{w:.2f}' for w in walls['plain'])
          + f' s -> best {plain:.2f} s, {n / plain:,.0f} steps/s')
    print(f'{prefix}with recorder: wall ' + ', '.join(f'{w:.2f}' for w in walls['recorded'])
          + f' s -> best {rec:.2f} s, {n / rec:,.0f} steps/s; recording overhead '
          f'{100 * overhead:+.0f} % (median of {len(walls["plain"])} pairs, 95 % interval '
          f'{100 * low:+.0f} .. {100 * high:+.0f} %; recorded slower in {slower})')


def print_composed(rate: float, inproc: float, walls: dict[str, list[float]],
                   composed: dict[str, list[float]], n: int, duration_s: float,
                   repeats: int) -> None:
    """The composed-mode lines (the in-process ping-pong and the composed lockstep
    trial, plain and recorded) and their two ratios.
    """
    plain, cplain = min(walls['plain']), min(composed['plain'])
    print(f'in-process ping-pong (two nodes, one EventsExecutor, one process; best of '
          f'{repeats}): {inproc:,.0f} round trips/s ({1e6 / inproc:.0f} µs each; '
          f'{inproc / rate:.2f} × the two-process ping-pong)')
    print_lockstep('composed ', f'lockstep_host, {duration_s:g} s at 1 kHz, N = {n}', composed, n)
    print(f'composed lockstep/in-process ping-pong ratio: {n / cplain / inproc:.2f}')
    print(f'composed/separate lockstep speed-up: {plain / cplain:.2f}')


# -- 4. ILC update against N ------------------------------------------------------------------

def bench_ilc_update(sizes: list[int], dt: float = 1e-3,
                     min_time_s: float = 0.3) -> list[dict[str, float]]:
    """Best-of time [µs] of one ``pd_type_update`` per N, without / with a 100 Hz
    Q-filter (order 2). Each size repeats until ``min_time_s`` (at least 3 runs).
    """
    import numpy as np

    from ilc_controller.ilc import ILCSettings, pd_type_update
    rng = np.random.default_rng(0)
    variants = {'no Q': ILCSettings(), 'Q 100 Hz': ILCSettings(q_cutoff_hz=100.0)}
    out = []
    for n in sizes:
        du = rng.standard_normal(n) * 1e-2
        sig = rng.standard_normal(n) * 1e-2
        row: dict[str, float] = {'n': n}
        for label, settings in variants.items():
            pd_type_update(du, sig, dt, settings)  # warm-up (imports, caches)
            times = []
            t_end = time.perf_counter() + min_time_s
            while len(times) < 3 or time.perf_counter() < t_end:
                t0 = time.perf_counter()
                pd_type_update(du, sig, dt, settings)
                times.append(time.perf_counter() - t0)
                if len(times) >= 1000:
                    break
            row[label] = min(times) * 1e6
        out.append(row)
    return out


# -- 4b. the other learning laws against N --------------------------------------------------

def bench_law_updates(sizes: list[int], dt: float = 1e-3, min_time_s: float = 0.3,
                      max_repeats: int = 20) -> list[dict[str, float]]:
    """Best-of time [µs] of one ``update`` per law and N (``ilc_controller.laws``,
    Table-1 rigid plant with the default PD, default settings): norm-optimal with the
    LTI model and with the LTV model (its per-trial rebuild from the trial's v
    included), gradient (β cached after the first update), inverse. One warm-up
    update per law and size (precomputations, caches), then repeats until
    ``min_time_s`` (at least 1 run; at most ``max_repeats``).
    """
    import numpy as np

    from ilc_controller.laws import (GradientSettings, InverseSettings, NormOptimalSettings,
                                     default_model, make_law)
    from ilc_model.pd_loop import closed_loop_lti
    from ilc_model.slider import LinearFrictionPlant
    plant = LinearFrictionPlant.rigid()
    lti = closed_loop_lti(plant, dt, 207.8, 4.10)
    ltv = default_model('norm_optimal', plant, dt, 207.8, 4.10)
    laws = {
        'norm-optimal': make_law('norm_optimal', NormOptimalSettings(), lti, dt),
        'norm-optimal LTV': make_law('norm_optimal', NormOptimalSettings(), ltv, dt),
        'gradient': make_law('gradient', GradientSettings(), lti, dt),
        'inverse': make_law('inverse', InverseSettings(), lti, dt),
    }
    rng = np.random.default_rng(0)
    out = []
    for n in sizes:
        t = np.arange(n) * dt
        trial = {'e': 1e-4 * rng.standard_normal(n),
                 'v': 0.05 * np.sin(2 * np.pi * t) * (np.sin(2 * np.pi * 0.5 * t) > 0)}
        du = 1e-2 * rng.standard_normal(n)
        row: dict[str, float] = {'n': n}
        for label, law in laws.items():
            law.update(du, trial)  # warm-up (stationary Riccati, β, impulse responses)
            times = []
            t_end = time.perf_counter() + min_time_s
            while not times or (time.perf_counter() < t_end and len(times) < max_repeats):
                t0 = time.perf_counter()
                law.update(du, trial)
                times.append(time.perf_counter() - t0)
            row[label] = min(times) * 1e6
        out.append(row)
    return out


# -- 4c. the MIMO and the constrained laws ----------------------------------------------------

def bench_mimo_update(n: int = 10_000, dt: float = 1e-3, repeats: int = 5,
                      law_name: str = 'mimo_norm_optimal') -> float:
    """Best-of time [s] of one ``law_name`` update (``mimo_norm_optimal`` or
    ``mimo_gradient``) for the two coupled joints of the gantry (7 % coupling, its PDs)
    at N samples; one warm-up update (the gains, the norm).
    """
    import numpy as np

    from ilc_controller.laws import LAW_SETTINGS, make_law
    from ilc_model.mimo_model import coupled_closed_loop
    from ilc_model.multi_axis import MultiAxisSimulation
    from ilc_model.simulation import SliderSimulation
    from ilc_model.slider import LinearFrictionPlant
    sims = [SliderSimulation(LinearFrictionPlant.rigid(), dt, joint_index=j) for j in (0, 1)]
    sim = MultiAxisSimulation(sims, ['x', 'y'], [0.0, 0.07, 0.07, 0.0])
    law = make_law(law_name, LAW_SETTINGS[law_name](),
                   coupled_closed_loop(sim, [623.3, 207.8], [12.84, 4.10]), dt)
    rng = np.random.default_rng(0)
    trial = {'e': 1e-4 * rng.standard_normal((2, n))}
    du = 1e-2 * rng.standard_normal((2, n))
    law.update(du, trial)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        law.update(du, trial)
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_constrained_update(sizes: list[int], dt: float = 1e-3) -> dict[int, float]:
    """Time [s] of a warm ``constrained`` update per N (Table-1 rigid loop, LTI): the
    first update (OSQP set-up) on a move that needs more than the 1 A limit, then the
    timed one on the error the model predicts for it (warm-started; best of 2).
    """
    import numpy as np

    from ilc_controller.laws import ConstrainedSettings, make_law
    from ilc_model.pd_loop import closed_loop_lti
    from ilc_model.slider import LinearFrictionPlant
    model = closed_loop_lti(LinearFrictionPlant.rigid(), dt, 207.8, 4.10)
    out = {}
    for n in sizes:
        t = np.arange(n)
        e = 2e-3 * np.sin(2 * np.pi * t / 1000.0)
        law = make_law('constrained', ConstrainedSettings(rate_limit_a_per_s=500.0), model, dt,
                       1.0)
        du = law.update(np.zeros(n), {'e': e})
        trial = {'e': e - model.forward(du)}
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            law.update(du, trial)
            times.append(time.perf_counter() - t0)
        out[n] = min(times)
    return out


def bench_constrained_total(n: int = 10_000, dt: float = 1e-3, limit_a: float = 3.0) -> float:
    """Time [s] of the second ``constrained`` update with the limit on the total current
    u_ff + u_fb (the Table-1 PD loop, ``FeedbackLoop``): printer moves of 0.1 s over N
    samples, which need more than ``limit_a``, run on the linear loop (no clip).
    """
    import numpy as np

    from ilc_controller.laws import ConstrainedSettings, make_law
    from ilc_model.loop import FeedbackLoop
    from ilc_model.pd_loop import sampled_closed_loop
    from ilc_model.slider import LinearFrictionPlant
    from trajectory_server.profiles import printer_profile
    loop = FeedbackLoop.from_pd_loop(sampled_closed_loop(LinearFrictionPlant.rigid(), dt,
                                                         207.8, 4.10))
    r = printer_profile(dt=dt, duration_s=n * dt, move_time_s=0.1).position
    free = loop.free(r)
    law = make_law('constrained', ConstrainedSettings(), loop, dt, limit_a)
    du = law.update(np.zeros(n), loop.trial(r, np.zeros(n), free))
    trial = loop.trial(r, du, free)
    t0 = time.perf_counter()
    law.update(du, trial)
    return time.perf_counter() - t0


# -- 5. analysis of a 50-iteration run ---------------------------------------------------------

def bench_analysis(work: Path, trials: int = 50, duration_s: float = 2.0,
                   dt: float = 1e-3) -> dict[str, float]:
    """Write a run folder of ``trials`` synthetic bags, time build_report's main [s]."""
    import contextlib
    import io

    import numpy as np

    from ilc_motion.synthetic import write_trial_bag
    from trajectory_server.profiles import printer_profile
    ref = printer_profile(dt=dt, duration_s=duration_s)
    run = work / 'analysis_run'
    t0 = time.perf_counter()
    shape = np.sin(2 * np.pi * ref.t / duration_s)
    du = np.zeros(ref.n)
    for k in range(trials):
        e = 5e-3 * 0.7 ** k * shape
        next_du = du + 1e-2 * 0.7 ** k * shape
        write_trial_bag(run / 'bags' / f'trial_{k:04d}', k, ref.position, ref.position - e,
                        dt, delta_u=du, next_delta_u=next_du, u_fb=207.8 * e,
                        start_ns=1_700_000_000_000_000_000 + k * 10**10)
        du = next_du
    t_write = time.perf_counter() - t0
    from ilc_motion.report import available_cpus
    from ilc_motion.report import main as report_main

    def report_s(workers: int) -> float:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = report_main([str(run), '--out', str(work / f'report_{workers}'),
                                '--workers', str(workers)])
        if code != 0:
            raise RuntimeError(f'build_report failed with exit code {code}')
        return time.perf_counter() - t0
    workers = available_cpus()
    return {'trials': trials, 'n': ref.n, 'write_s': t_write, 'report_s': report_s(workers),
            'workers': workers, 'report_1_s': report_s(1) if workers > 1 else None}


# -- 5b. numeric hot paths -------------------------------------------------------------------

def _best_of(fn, repeats: int = 3) -> float:
    """Best wall time [s] of ``repeats`` calls of ``fn()``."""
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_hot_paths(steps: int = 5000, lffc_samples: int = 20_000) -> dict[str, float]:
    """Per-call costs of the plant step [µs], the LFFC sample [µs] and the default
    design check [s] (see the module docstring, 5b).
    """
    from ilc_controller.convergence import analyze_convergence
    from ilc_controller.ilc import ILCSettings
    from ilc_controller.lffc import MRASFeedforward
    from ilc_model.disturbance import Disturbance, VaryingDisturbance
    from ilc_model.slider import LinearFrictionPlant
    from ilc_model.simulation import SliderSimulation
    from trajectory_server.profiles import printer_profile
    dt = 1e-3
    out: dict[str, float] = {}
    varying = VaryingDisturbance(force_spread_n=1.0, start_spread_s=1.0, noise_std_n=0.5)
    for model in ('rigid', 'flexible'):
        for label, spec in (('', None), ('_varying', varying)):
            sim = SliderSimulation(getattr(LinearFrictionPlant, model)(), dt,
                                   disturbance=Disturbance(), varying=spec)

            def run_steps(sim=sim) -> None:
                sim.reset(0)
                for k in range(steps):
                    sim.step(0.3 if (k // 200) % 2 else -0.3)
            out[f'step_{model}{label}_us'] = _best_of(run_steps) / steps * 1e6
    lffc = MRASFeedforward()
    feedforward, adapt = lffc.feedforward, lffc.adapt

    def run_lffc() -> None:
        for _ in range(lffc_samples):
            adapt(feedforward(0.5, 3.0) * 0.01, dt)
    out['lffc_us'] = _best_of(run_lffc) / lffc_samples * 1e6
    ref = printer_profile(dt=dt)

    def design_check() -> None:
        for model in ('rigid', 'flexible'):
            analyze_convergence(getattr(LinearFrictionPlant, model)(), dt, 207.8, 4.10,
                                ILCSettings(), reference=ref, disturbance=Disturbance(2.0, 8.0))
    out['design_s'] = _best_of(design_check)
    return out


def print_offline(args: argparse.Namespace) -> None:
    sizes = [10 ** e for e in range(3, args.ilc_max_exp + 1)]
    rows = bench_ilc_update(sizes)
    print('ILC update pd_type_update (best of repeats):')
    print(f'  {"N":>9} {"no Q [µs]":>11} {"µs/sample":>10} {"Q 100 Hz [µs]":>14} '
          f'{"µs/sample":>10}')
    for row in rows:
        n = int(row['n'])
        print(f'  {n:>9,d} {row["no Q"]:>11,.0f} {row["no Q"] / n:>10.4f} '
              f'{row["Q 100 Hz"]:>14,.0f} {row["Q 100 Hz"] / n:>10.4f}')
    law_rows = bench_law_updates(sizes)
    labels = [k for k in law_rows[0] if k != 'n']
    print('learning-law update (best of repeats; µs per update, µs/sample):')
    print('  ' + f'{"N":>9}' + ''.join(f' {label:>18} {"µs/sample":>9}' for label in labels))
    for row in law_rows:
        n = int(row['n'])
        print('  ' + f'{n:>9,d}' + ''.join(f' {row[label]:>18,.0f} {row[label] / n:>9.3f}'
                                         for label in labels))
    at = {int(row['n']): row for row in law_rows}.get(10_000)
    if at is not None:
        print(f'norm-optimal update N=10000: {at["norm-optimal"] / 1e3:.1f} ms')
        print(f'norm-optimal LTV update N=10000: {at["norm-optimal LTV"] / 1e3:.1f} ms')
    print(f'MIMO norm-optimal update N=10000: {bench_mimo_update() * 1e3:.1f} ms')
    print(f'MIMO gradient update N=10000: {bench_mimo_update(law_name="mimo_gradient") * 1e3:.1f}'
          ' ms')
    for n, cost in bench_constrained_update([1_000, 10_000, 100_000]).items():
        print(f'constrained update N={n}: {cost * 1e3:.1f} ms')
    print(f'constrained update, total current N=10000: {bench_constrained_total() * 1e3:.1f} ms')
    with tempfile.TemporaryDirectory(prefix='ilc_bench_analysis_') as tmp:
        a = bench_analysis(Path(tmp), trials=args.analysis_trials,
                           duration_s=args.analysis_duration)
    one = (f'; --workers 1: {a["report_1_s"]:.2f} s' if a['report_1_s'] is not None else '')
    print(f'analysis: build_report.py main on {a["trials"]} synthetic trial bags '
          f'(N = {a["n"]} each), {a["workers"]} workers: {a["report_s"]:.2f} s '
          f'({a["report_s"] / a["trials"] * 1e3:.0f} ms/trial{one}; writing the bags took '
          f'{a["write_s"]:.2f} s)')
    h = bench_hot_paths()
    print(f'plant step: {h["step_rigid_us"]:.1f} µs rigid, {h["step_flexible_us"]:.1f} µs '
          f'flexible; with a varying disturbance {h["step_rigid_varying_us"]:.1f} / '
          f'{h["step_flexible_varying_us"]:.1f} µs; LFFC sample: {h["lffc_us"]:.2f} µs; '
          f'default design check (rigid + flexible): {h["design_s"]:.2f} s')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description='Benchmarks of the lockstep loop: prints one line of figures per benchmark.',
        epilog='\n\n'.join(__doc__.split('\n\n')[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--role', choices=['ping', 'pong', 'inproc', 'callback'],
                        help=argparse.SUPPRESS)
    parser.add_argument('--round-trips', type=int, default=10_000,
                        help='ping-pong round trips (default %(default)s)')
    parser.add_argument('--duration', type=float, default=10.0,
                        help='lockstep trial length [s] (default %(default)s)')
    parser.add_argument('--repeats', type=int, default=2,
                        help='in-process ping-pong runs, the best kept (default %(default)s)')
    parser.add_argument('--pairs', type=int, default=12,
                        help='plain + recorded lockstep trial pairs, separate and composed '
                             "(default %(default)s; with 6 the overhead's 95 %% interval "
                             'was tens of points wide)')
    parser.add_argument('--ilc-max-exp', type=int, default=6,
                        help='ILC update benchmark up to N = 10^E (default %(default)s)')
    parser.add_argument('--analysis-trials', type=int, default=50,
                        help='synthetic trial bags for the analysis benchmark '
                             '(default %(default)s)')
    parser.add_argument('--analysis-duration', type=float, default=2.0,
                        help='length of each synthetic trial [s] (default %(default)s)')
    parser.add_argument('--only-offline', action='store_true',
                        help='only the benchmarks without ROS (ILC update, analysis, hot paths)')
    args = parser.parse_args(argv)
    if args.role == 'callback':
        _callback_role(args.duration)
        return 0
    if args.role:
        _pingpong_role(args.role, args.round_trips)
        return 0
    dt = 1e-3
    n = int(round(args.duration / dt))
    print(f'machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, '
          f'Python {platform.python_version()}, {platform.platform()}')
    print('load average (1/5/15 min): ' + ', '.join(f'{x:.2f}' for x in os.getloadavg()))
    print_offline(args)
    if args.only_offline:
        return 0
    with DomainLease() as lease:
        print(f'ROS_DOMAIN_ID {lease.domain_id}, localhost discovery')
        rate = bench_pingpong(lease.domain_id, args.round_trips)
        print(f'ping-pong (EventsExecutor, JointState, {args.round_trips} round trips): '
              f'{rate:,.0f} round trips/s ({1e6 / rate:.0f} µs each)')
        inproc = max(bench_inprocess_pingpong(lease.domain_id, args.round_trips)
                     for _ in range(args.repeats))
        cb_pd, cb_lffc = bench_state_callback(lease.domain_id, args.duration)
        print(f'pd_controller state callback (in-process, no transport; command publish '
              f'included): {cb_pd:.2f} µs/sample PD/ILC (best of 5 trials), {cb_lffc:.2f} '
              'µs/sample LFFC (1 trial)')
        with tempfile.TemporaryDirectory(prefix='ilc_bench_') as tmp:
            walls = bench_lockstep(lease.domain_id, Path(tmp), args.duration, dt, args.pairs)
        with tempfile.TemporaryDirectory(prefix='ilc_bench_composed_') as tmp:
            composed = bench_lockstep(lease.domain_id, Path(tmp), args.duration, dt,
                                      args.pairs, composed=True)
    steps = n / min(walls['plain'])
    print_lockstep('', f'{args.duration:g} s at 1 kHz, N = {n}', walls, n)
    print_composed(rate, inproc, walls, composed, n, args.duration, args.repeats)
    print(f'lockstep/ping-pong ratio: {steps / rate:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
