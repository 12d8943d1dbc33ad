"""Benchmarks 2, 3, 2c and 3c (``make bench``): the lockstep closed loop of slider_sim +
pd_controller (separate processes, or composed in one), plain and recorded trials in
pairs: wall times, steps/s and the recording overhead with its bootstrap interval.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ilc_motion.launcher import (
    NodeProcess,
    NodeSpec,
    package_prefix,
    wait_until,
)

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
        from ilc_interfaces.msg import Feedforward, TrialData, TrialStart
        from ilc_motion.executor_thread import ExecutorThread, make_executor
        from ilc_motion_common import qos, topics
        from ilc_motion_common.graph_guard import trial_start_msg
        from ilc_motion_common.messages import feedforward_message
        from ilc_motion_common.reference_msg import reference_to_msg
        from rclpy.signals import SignalHandlerOptions
        from trajectory_msgs.msg import JointTrajectory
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
