"""The four nodes on live topics, each test in its own ROS domain.

Every wait is on an event with a deadline (``Probe.wait_for`` / ``wait_until``),
never a fixed sleep. Expected values come from the pure maths modules.
"""
from __future__ import annotations

import math
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from ilc_motion.launcher import NodeProcess, NodeSpec, wait_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from ilc_interfaces.msg import Feedforward, LearnerStatus, TrialData, TrialStart  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from ilc_motion_common import qos, topics  # noqa: E402
from ilc_motion_common.array_codec import read_feedforward, read_trial_data  # noqa: E402
from ilc_motion_common.messages import feedforward_message, trial_data_message  # noqa: E402
from ilc_motion_common.reference_msg import reference_from_msg  # noqa: E402

DT = 0.001
DT_NS = 1_000_000
STARTUP_S = 20.0   # node start + discovery on a loaded 2-core machine
SIM = ('slider_sim', 'slider_sim')
TRAJ = ('trajectory_server', 'trajectory_server')
PD = ('ilc_controller', 'pd_controller')
LEARNER = ('ilc_controller', 'ilc_learner')


def spec(which: tuple[str, str], **parameters: Any) -> NodeSpec:
    package, executable = which
    return NodeSpec(package, executable, executable, parameters=parameters)


class Probe:
    """Subscriptions that collect messages, and publishers, on the test's node."""

    def __init__(self, node) -> None:
        self.node = node
        self.cond = threading.Condition()
        self.msgs: dict[str, list] = defaultdict(list)

    def listen(self, topic: str, msg_type, qos_profile) -> None:
        def callback(msg, topic=topic) -> None:
            with self.cond:
                self.msgs[topic].append(msg)
                self.cond.notify_all()
        self.node.create_subscription(msg_type, topic, callback, qos_profile)

    def wait_for(self, predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
        """Wait until ``predicate()`` (called under the lock) is ready and return it:
        ready = not None, not False and not an empty list (arrays count as ready).
        """
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                result = predicate()
                if result is not None and result is not False and not (
                        isinstance(result, list) and not result):
                    return result
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f'timed out after {timeout_s:.1f} s waiting for {what}')
                self.cond.wait(min(remaining, 0.1))

    def states(self, n: int) -> list[JointState]:
        """Received states stamped n·dt."""
        return [m for m in self.msgs[topics.SLIDER_STATE]
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == n * DT_NS]

    def feedforward(self, k: int, joint: int | None = 0):
        """Δu_k of the first joint (N,), or of every joint (n_joints, N) with ``joint``
        None.
        """
        for msg in reversed(self.msgs[topics.FEEDFORWARD]):
            ff = read_feedforward(msg)
            if ff.trial == k:
                return (ff.values if joint is None else ff.values[joint]).copy()
        return None

    def trial(self, k: int, joint: str | None = topics.SLIDER_JOINT):
        """Trial k's signals of one joint (1-D), or of every joint ((n_joints, N), t
        (N,)) with ``joint`` None.
        """
        for msg in reversed(self.msgs[topics.TRIAL_DATA]):
            data = read_trial_data(msg)
            if data.trial == k:
                signals = data.signals if joint is None else data.joint_signals(joint)
                return {name: value.copy() for name, value in signals.items()}
        return None


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def wait_matched(publisher, subscribers: int, timeout_s: float = STARTUP_S) -> None:
    wait_until(lambda: publisher.get_subscription_count() >= subscribers, timeout_s,
               what=f'{subscribers} subscriber(s) on {publisher.topic_name}')


def wait_publishers(node, topic: str, count: int = 1, timeout_s: float = STARTUP_S) -> None:
    wait_until(lambda: node.count_publishers(topic) >= count, timeout_s,
               what=f'{count} publisher(s) on {topic}')


def command(n: int, current_a: float) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * DT_NS, 1_000_000_000)
    msg.name = [topics.MOTOR_JOINT]
    msg.effort = [current_a]
    return msg


def default_simulation(**overrides: Any):
    """The simulator slider_sim builds from its default parameters (plus overrides):
    its one joint's SliderSimulation.
    """
    from slider_sim.sim_params import PARAMETERS, build_simulation
    params = {s.name: s.default for s in PARAMETERS}
    params.update(overrides)
    return build_simulation(params).joints[0]


def exits_with_error(proc: NodeProcess, text: str) -> None:
    assert proc.wait(timeout_s=STARTUP_S) == 1, proc.log_text()
    log = proc.log_text()
    assert text in log, log
    assert 'Traceback' not in log, log


# --------------------------------------------------------------------------- plant
def plant_under_probe(launch_node, probe: Probe, **params):
    """slider_sim with ``params``, the probe listening to its state and holding the
    trial/start and command publishers, all matched: (start, cmd, sim process). The
    probe reads the state as the recorder does (transient_local): a state published
    just before its subscription matched still arrives.
    """
    probe.listen(topics.SLIDER_STATE, JointState, qos.SAMPLE_WRITER)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    cmd = probe.node.create_publisher(JointState, topics.SLIDER_COMMAND, qos.STREAM)
    sim_proc = launch_node(spec(SIM, **params))
    wait_matched(start, 1)
    wait_matched(cmd, 1)
    wait_publishers(probe.node, topics.SLIDER_STATE)
    return start, cmd, sim_proc


def test_plant_resends_state_0_and_answers_a_command_with_the_next_state(
        launch_node, probe: Probe) -> None:
    start, cmd, sim_proc = plant_under_probe(launch_node, probe, disturbance_start_s=0.0)
    start.publish(trial_start_msg(3, 0))
    # No command yet: the plant publishes state 0 and resends it.
    probe.wait_for(lambda: len(probe.states(0)) >= 2, 5.0, 'state 0 resent')
    cmd.publish(command(0, 1.5))
    (state1,) = probe.wait_for(lambda: probe.states(1), 5.0, 'state 1')

    sim = default_simulation(disturbance_start_s=0.0)
    sim.reset(3)
    y0, v0 = sim.measurement()
    sim.step(1.5)
    y1, v1 = sim.measurement()
    state0 = probe.states(0)[0]
    assert list(state0.name) == [topics.SLIDER_JOINT]
    assert (state0.position[0], state0.velocity[0], state0.effort[0]) == (y0, v0, 0.0)
    np.testing.assert_allclose([state1.position[0], state1.velocity[0]], [y1, v1],
                               rtol=0, atol=1e-15)
    assert state1.effort[0] == pytest.approx(5.7 * 1.5)
    assert y1 > 0.0 and v1 > 0.0
    assert sim_proc.is_running()


def test_plant_logs_and_ignores_nan_and_inf_commands(launch_node, probe: Probe) -> None:
    start, cmd, sim_proc = plant_under_probe(launch_node, probe, first_state_resend_s=5.0)
    start.publish(trial_start_msg(0, 0))
    probe.wait_for(lambda: probe.states(0), 5.0, 'state 0')
    for bad in (math.nan, math.inf, -math.inf):
        cmd.publish(command(0, bad))
    wait_until(lambda: sim_proc.log_text().count('non-finite motor current') >= 3, 5.0,
               what='three errors about non-finite currents')
    assert sim_proc.is_running()
    assert not probe.states(1), 'a bad command must not advance the plant'
    cmd.publish(command(0, 0.5))
    probe.wait_for(lambda: probe.states(1), 5.0, 'state 1 after a good command')
    assert 'nan' in sim_proc.log_text() and 'inf' in sim_proc.log_text()


# ----------------------------------------------------------------------- reference
def test_reference_is_latched_and_complete(launch_node, probe: Probe) -> None:
    from trajectory_server.profiles import printer_profile
    proc = launch_node(spec(TRAJ, duration_s=1.5))
    wait_until(lambda: 'published reference' in proc.log_text(), STARTUP_S,
               what='the reference to be published')
    probe.listen(topics.REFERENCE, JointTrajectory, qos.LATCHED)  # subscribe late
    (msg,) = probe.wait_for(lambda: probe.msgs[topics.REFERENCE], STARTUP_S, 'the reference')
    expected = printer_profile(dt=DT, duration_s=1.5)
    assert list(msg.joint_names) == [topics.SLIDER_JOINT]
    assert len(msg.points) == expected.n == 1500
    for n in (0, 1, 777, 1499):
        p = msg.points[n]
        assert len(p.positions) == len(p.velocities) == len(p.accelerations) == 1
        assert p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec == n * DT_NS
    ref = reference_from_msg(msg)
    assert ref.dt == DT and ref.joint_names == (topics.SLIDER_JOINT,)
    assert ref.position.shape == (1, 1500)    # (n_joints, N)
    np.testing.assert_array_equal(ref.position[0], expected.position)
    np.testing.assert_array_equal(ref.velocity[0], expected.velocity)
    np.testing.assert_array_equal(ref.acceleration[0], expected.acceleration)


# ------------------------------------------------------------------------- learner
def test_learner_publishes_the_pd_type_update_and_stores_the_trial(
        launch_node, probe: Probe, tmp_path: Path) -> None:
    from ilc_controller.ilc import ILCSettings, pd_type_update
    from ilc_controller.trial_store import TrialStore
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    store_dir = tmp_path / 'learner'
    launch_node(spec(TRAJ, duration_s=0.5))
    # random signals give a Δu of tens of A: no drive limit here (the law's output is
    # what is compared)
    learner = launch_node(spec(LEARNER, storage_dir=str(store_dir), current_limit_a=0.0))
    du0 = probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    np.testing.assert_array_equal(du0, np.zeros(500))

    rng = np.random.default_rng(1)
    n = 500
    r = np.sin(np.arange(n) * DT * 4.0)
    y = r - 1e-3 * rng.standard_normal(n)
    u_fb = rng.standard_normal(n)
    trial = {'t': np.arange(n) * DT, 'r': r, 'y': y, 'v': np.zeros(n), 'e': r - y,
             'u_fb': u_fb, 'u_ff': np.zeros(n), 'u': u_fb}
    wait_matched(data_pub, 1)
    data_pub.publish(trial_data_message(0, trial))
    du1 = probe.wait_for(lambda: probe.feedforward(1), 10.0, 'Δu tagged 1')
    expected = pd_type_update(np.zeros(n), u_fb, DT, ILCSettings())
    np.testing.assert_allclose(du1, expected, rtol=0, atol=1e-12)
    stored = TrialStore(store_dir).load(0)       # per-joint arrays: (1, N) for one joint
    np.testing.assert_array_equal(stored['u_fb'], [u_fb])
    np.testing.assert_allclose(stored['next_delta_u'], [expected], rtol=0, atol=1e-12)

    # Trial data 0 again: already learned, ignored (no trial learned twice).
    data_pub.publish(trial_data_message(0, trial))
    wait_until(lambda: 'trial 0 already learned' in learner.log_text(), 10.0,
               what='the duplicate to be ignored')
    assert probe.feedforward(2) is None
    # Malformed: wrong length for trial 1 -> clear error, learner alive.
    short = {name: value[:100] for name, value in trial.items()}
    data_pub.publish(trial_data_message(1, short))
    wait_until(lambda: 'trial data 1 rejected' in learner.log_text(), 10.0,
               what='the short trial to be rejected')
    assert learner.is_running()


def test_learner_runs_the_norm_optimal_law_with_a_current_limit(
        launch_node, probe: Probe) -> None:
    """law:=norm_optimal (LTV model from the Table-1 plant): the published Δu_1 is the
    in-process law's, projected onto the limit, and the status says so.
    """
    from ilc_controller.laws import NormOptimalSettings, default_model, make_law
    from ilc_model.slider import LinearFrictionPlant
    probe.listen(topics.FEEDFORWARD, Feedforward, qos.LATCHED)
    probe.listen(topics.LEARNER_STATUS, LearnerStatus, qos.LATCHED)
    data_pub = probe.node.create_publisher(TrialData, topics.TRIAL_DATA, qos.LATCHED)
    launch_node(spec(TRAJ, duration_s=0.5))
    launch_node(spec(LEARNER, law='norm_optimal', current_limit_a=0.2))
    probe.wait_for(lambda: probe.feedforward(0), STARTUP_S, 'Δu tagged 0')
    n = 500
    t = np.arange(n) * DT
    r = 0.01 * np.sin(t * 8.0)
    y = r - 1e-3 * np.sin(t * 20.0)
    trial = {'t': t, 'r': r, 'y': y, 'v': np.gradient(y, DT), 'e': r - y,
             'u_fb': np.zeros(n), 'u_ff': np.zeros(n), 'u': np.zeros(n)}
    wait_matched(data_pub, 1)
    data_pub.publish(trial_data_message(0, trial))
    du1 = probe.wait_for(lambda: probe.feedforward(1), 20.0, 'Δu tagged 1')
    law = make_law('norm_optimal', NormOptimalSettings(),
                   default_model('norm_optimal', LinearFrictionPlant.rigid(), DT, 207.8, 4.10),
                   DT, current_limit_a=0.2)
    expected = law.update(np.zeros(n), trial)
    assert law.limit_active
    np.testing.assert_allclose(du1, expected, rtol=0, atol=1e-12)
    assert np.max(np.abs(du1)) <= 0.2
    probe.wait_for(lambda: any(m.current_limit_active_samples > 0
                               for m in probe.msgs[topics.LEARNER_STATUS]), 10.0,
                   'the limit in the status')


def _unstable_model(path: Path) -> str:
    path.write_text('plant: {a: [[1.0, 0.001], [0.0, 1.01]], b: [[0.0], [0.02]], '
                    'c: [[1.0, 0.0]], d: [[0.0]], dt: 0.001}\n')
    return 'not stable'


def _pickled_code(path: Path) -> str:
    import pickle
    path.write_bytes(pickle.dumps(print))        # names builtins.print: not a model
    return 'refused the pickle'


def _measured_response(path: Path) -> str:
    from ilc_model.frequency_response import FrequencyResponse
    FrequencyResponse(np.array([0.0, 1.0]), np.ones(2), np.ones(2), DT).save(path)
    return 'has no state space'


@pytest.mark.parametrize('name, make', [('model.yaml', _unstable_model),
                                        ('model.pkl', _pickled_code),
                                        ('frf.npz', _measured_response)],
                         ids=['unstable', 'pickle of code', 'measured response'])
def test_learner_refuses_a_bad_model_file(launch_node, tmp_path: Path, name, make) -> None:
    bad = tmp_path / name
    what = make(bad)
    launch_node(spec(TRAJ, duration_s=0.5))
    learner = launch_node(spec(LEARNER, law='norm_optimal', model_file=str(bad)))
    wait_until(lambda: what in learner.log_text(), STARTUP_S,
               what=f'the design model {name} to be refused ({what})')


# ---------------------------------------------------------------- lockstep loop
def test_lockstep_trial_matches_simulate_closed_loop(launch_node, probe: Probe) -> None:
    from ilc_controller.pd import PDController
    from ilc_controller.closed_loop import simulate_closed_loop
    from trajectory_server.profiles import printer_profile
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    ff_pub = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    n = 1000
    delta_u = 0.05 * np.sin(np.arange(n) * DT * 2 * math.pi * 3.0)
    ff_pub.publish(feedforward_message(0, delta_u))
    launch_node(spec(TRAJ, duration_s=1.0))
    sim_params = dict(disturbance_start_s=0.5, noise_std_m=1e-6, noise_seed=7)
    launch_node(spec(SIM, **sim_params))
    pd = launch_node(spec(PD))
    wait_matched(start, 2)
    wait_matched(ff_pub, 1)
    wait_until(lambda: 'reference: 1000 samples' in pd.log_text()
               and 'feed-forward tagged 0: 1000 values' in pd.log_text(), STARTUP_S,
               what='the controller to get the reference and Δu_0')
    t0 = time.monotonic()
    start.publish(trial_start_msg(0, 0))
    trial = probe.wait_for(lambda: probe.trial(0), 20.0, 'trial data 0')
    wall = time.monotonic() - t0

    # An ILC trial (k = 1) with another Δu: the same TrialController path, trial 1's noise.
    delta_u1 = delta_u + 0.02 * np.cos(np.arange(n) * DT * 2 * math.pi * 5.0)
    ff_pub.publish(feedforward_message(1, delta_u1))
    wait_until(lambda: 'feed-forward tagged 1: 1000 values' in pd.log_text(), 10.0,
               what='the controller to get Δu_1')
    start.publish(trial_start_msg(1, 1))
    trial1 = probe.wait_for(lambda: probe.trial(1), 20.0, 'trial data 1')

    sim = default_simulation(**sim_params)
    ref = printer_profile(dt=DT, duration_s=1.0)
    for k, got, du in ((0, trial, delta_u), (1, trial1, delta_u1)):
        expected = simulate_closed_loop(sim, ref, PDController(207.8, 4.10), du, trial=k)
        assert list(got) == list(expected)
        for name in expected:
            np.testing.assert_allclose(got[name], expected[name], rtol=0, atol=1e-9,
                                       err_msg=f'trial {k} {name}')
        assert np.max(np.abs(got['e'])) > 1e-4  # a real trial, not zeros
    print(f'lockstep: {n} samples in {wall:.2f} s ({n / wall:.0f} round trips/s)')


def test_controller_rejects_feedforward_of_the_wrong_length(launch_node, probe: Probe) -> None:
    probe.listen(topics.TRIAL_DATA, TrialData, qos.LATCHED)
    ff_pub = probe.node.create_publisher(Feedforward, topics.FEEDFORWARD, qos.LATCHED)
    start = probe.node.create_publisher(TrialStart, topics.TRIAL_START, qos.STREAM)
    launch_node(spec(TRAJ, duration_s=0.3))
    launch_node(spec(SIM))
    pd = launch_node(spec(PD))
    wait_until(lambda: 'reference: 300 samples' in pd.log_text(), STARTUP_S,
               what='the controller to get the reference')
    wait_matched(ff_pub, 1)
    good = np.full(300, 0.01)
    ff_pub.publish(feedforward_message(0, good))
    wait_until(lambda: 'feed-forward tagged 0: 300 values' in pd.log_text(), 10.0,
               what='the good feed-forward to be accepted')
    ff_pub.publish(feedforward_message(0, np.ones(299)))
    wait_until(lambda: 'feed-forward tagged 0 rejected: 299 values' in pd.log_text(), 10.0,
               what='the wrong-length feed-forward to be rejected')
    assert pd.is_running()
    # The previous (good) Δu tagged 0 is kept: trial 0 runs with it.
    wait_matched(start, 2)
    start.publish(trial_start_msg(0, 0))
    trial = probe.wait_for(lambda: probe.trial(0), 20.0, 'trial data 0')
    np.testing.assert_array_equal(trial['u_ff'], good)


# ------------------------------------------------------------ bad configuration
@pytest.mark.parametrize('which, parameters, message', [
    (SIM, {'mass_kgg': 0.3}, 'unknown parameter(s): mass_kgg'),
    (SIM, {'mass_kg': -0.3}, 'mass_kg = -0.3 is out of range'),
    (SIM, {'dt_s': 0.0}, 'dt_s = 0.0 is out of range'),
    (LEARNER, {'learning_signal': 'psychic'}, "learning_signal = 'psychic' is not one of"),
    (TRAJ, {'profile': 'csv', 'csv_path': '/nonexistent/ref.csv'}, 'cannot open'),
], ids=['unknown', 'negative-mass', 'zero-dt', 'bad-choice', 'missing-csv'])
def test_bad_parameters_exit_with_code_1_and_a_clear_message(
        launch_node, which, parameters, message) -> None:
    exits_with_error(launch_node(spec(which, **parameters)), message)


def test_malformed_csv_reference_exits_with_code_1(launch_node, tmp_path: Path) -> None:
    csv = tmp_path / 'ref.csv'
    csv.write_text('t,position\n0.0,0.0\n0.001,0.1\n0.002,oops\n0.003,0.2\n')
    proc = launch_node(spec(TRAJ, profile='csv', csv_path=str(csv)))
    exits_with_error(proc, 'row 4')


# ------------------------------------- non-repeating disturbances, start from rest
def test_plant_applies_the_varying_disturbance_of_each_trial(launch_node, probe: Probe) -> None:
    """Random step and band-limited force over the lockstep: the states of trials 1 and
    2 under a constant current are those of the pure-numpy simulator and differ from
    each other.
    """
    params = dict(disturbance_start_s=0.1, disturbance_force_spread_n=1.0,
                  disturbance_start_spread_s=0.05, disturbance_noise_std_n=0.5,
                  disturbance_noise_bandwidth_hz=20.0, disturbance_seed=3)
    start, cmd, _ = plant_under_probe(launch_node, probe, **params)
    n = 300
    got = {}
    for k in (1, 2):
        probe.msgs[topics.SLIDER_STATE].clear()
        start.publish(trial_start_msg(k, 0))
        for i in range(n):
            probe.wait_for(lambda i=i: probe.states(i), 10.0, f'state {i} of trial {k}')
            cmd.publish(command(i, 0.1))
        probe.wait_for(lambda: probe.states(n), 10.0, f'state {n} of trial {k}')
        got[k] = np.array([probe.states(i)[0].position[0] for i in range(n + 1)])
        sim = default_simulation(**params)
        sim.reset(k)
        expected = [sim.measurement()[0]]
        for _ in range(n):
            sim.step(0.1)
            expected.append(sim.measurement()[0])
        np.testing.assert_allclose(got[k], expected, rtol=0, atol=1e-15)
    assert not np.allclose(got[1], got[2])


@pytest.mark.parametrize('parameters, message', [
    ({'disturbance_start_spread_s': 9.0},
     'disturbance_start_spread_s = 9.0 s must be <= the nominal step start 8.0 s'),
    ({'disturbance_noise_std_n': 0.1, 'disturbance_noise_bandwidth_hz': 600.0},
     'disturbance_noise_bandwidth_hz = 600.0 Hz must be below the Nyquist rate'),
], ids=['spread-before-start', 'bandwidth-above-nyquist'])
def test_bad_varying_disturbance_exits_with_code_1(launch_node, parameters, message) -> None:
    exits_with_error(launch_node(spec(SIM, **parameters)), message)


def test_reference_away_from_rest_is_warned_about(launch_node) -> None:
    faded = launch_node(spec(TRAJ, profile='sinusoid', frequency_hz=2.0, duration_s=1.0))
    wait_until(lambda: 'published reference' in faded.log_text(), STARTUP_S,
               what='the faded-in reference to be published')
    assert 'does not start at rest' not in faded.log_text()
    faded.stop()  # the next one logs to the same file (same node name)
    bare = launch_node(spec(TRAJ, profile='sinusoid', frequency_hz=2.0, duration_s=1.0,
                            fade_in_s=0.0))
    wait_until(lambda: ("reference 'sinusoid' does not start at rest: ṙ(0) = 0.628319 m/s "
                        'is not 0') in bare.log_text(), STARTUP_S,
               what='the warning about the bare sinusoid')
    bare.stop()
    short = launch_node(spec(TRAJ, profile='sinusoid', duration_s=0.2))
    exits_with_error(short, 'fade_in_s = 0.5 s is longer than the reference (0.2 s)')
