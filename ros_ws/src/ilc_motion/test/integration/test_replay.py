"""replay_bag.py onto live topics in a leased domain: content and timing."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion.synthetic import TOPIC_TYPES, write_trial_bag  # noqa: E402

ROOT = Path(__file__).resolve().parents[5]
N, DT = 200, 1e-3
WALL_S = 1.5          # receive-time span of the bag's states [s]


@pytest.fixture(scope='module')
def replay_bag(load_script) -> ModuleType:
    """scripts/replay_bag.py, the command under test (its message_class too)."""
    return load_script('replay_bag')


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    t = np.arange(N) * DT
    r = 0.02 * np.sin(2 * np.pi * 5 * t)
    return write_trial_bag(tmp_path / 'bags' / 'trial_0003', 3, r, r - 1e-4 * np.cos(t), DT,
                           delta_u=0.01 * np.sin(t), next_delta_u=0.02 * np.sin(t),
                           u_fb=0.1 * np.cos(t), lffc_parameters=[(0.05, (1, 2, 3, 4)),
                                                                  (0.15, (5, 6, 7, 8))],
                           wall_duration_s=WALL_S)


def _bag_messages(bag: Path) -> tuple[dict[str, list[bytes]], int]:
    """Raw CDR per topic in bag order, and the receive-time span [ns]."""
    from rosbags.highlevel import AnyReader
    out: dict[str, list[bytes]] = defaultdict(list)
    stamps = []
    with AnyReader([bag]) as reader:
        for conn, ts, raw in reader.messages():
            out[conn.topic].append(bytes(raw))
            stamps.append(ts)
    return dict(out), max(stamps) - min(stamps)


class Probe:
    """Raw subscriptions (reliable, volatile, deep) on every bag topic."""

    def __init__(self, node, topics: list[str], message_class: Callable[[str], Any]) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.lock = threading.Lock()
        self.got: dict[str, list[bytes]] = defaultdict(list)
        self.times: dict[str, list[float]] = defaultdict(list)
        self.subs = [node.create_subscription(message_class(TOPIC_TYPES[t]), t,
                                              self._cb(t), qos, raw=True) for t in topics]

    def _cb(self, topic: str):
        def cb(data: bytes) -> None:
            with self.lock:
                self.got[topic].append(bytes(data))
                self.times[topic].append(time.monotonic())
        return cb

    def count(self) -> int:
        with self.lock:
            return sum(len(v) for v in self.got.values())


def _replay(bag: Path, domain_id: int, *args: str) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.Popen([sys.executable, str(ROOT / 'scripts' / 'replay_bag.py'), str(bag),
                             '--domain-id', str(domain_id), '--wait-subscribers', '20',
                             '--quiet', *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f'replay did not finish within {timeout_s} s: {err}')
    assert proc.returncode == 0, err
    return err


def test_fast_replay_delivers_every_message_unchanged(small_bag: Path, domain_id: int,
                                                      ros_node, replay_bag: ModuleType) -> None:
    expected, _ = _bag_messages(small_bag)
    probe = Probe(ros_node, sorted(expected), replay_bag.message_class)
    total = sum(len(v) for v in expected.values())
    assert total == 2 * N + 1 + 7   # N+1 states, N commands; start, ref, 2 ff, 2 lffc, data
    proc = _replay(small_bag, domain_id, '--rate', '0')
    _finish(proc)
    wait_until(lambda: probe.count() >= total, 20.0, what=f'{total} replayed messages')
    with probe.lock:  # the replay has exited: an extra message would make the counts differ
        assert {t: len(v) for t, v in probe.got.items()} == \
            {t: len(v) for t, v in expected.items()}
        for topic, msgs in expected.items():
            assert probe.got[topic] == msgs, topic   # identical CDR, in order


def test_topic_filter(small_bag: Path, domain_id: int, ros_node,
                      replay_bag: ModuleType) -> None:
    expected, _ = _bag_messages(small_bag)
    probe = Probe(ros_node, ['/reference', '/slider/state', '/slider/command'],
                  replay_bag.message_class)
    proc = _replay(small_bag, domain_id, '--rate', '0', '--topics', 'reference', '/slider/state',
                   '--wait-subscribers', '5')
    _finish(proc)
    want = len(expected['/reference']) + len(expected['/slider/state'])
    wait_until(lambda: probe.count() >= want, 20.0, what='filtered messages')
    with probe.lock:
        assert probe.got['/slider/state'] == expected['/slider/state']
        assert probe.got['/reference'] == expected['/reference']
        assert not probe.got.get('/slider/command')


def test_original_timing_takes_about_the_bag_duration(small_bag: Path, domain_id: int,
                                                      ros_node, replay_bag: ModuleType) -> None:
    expected, span_ns = _bag_messages(small_bag)
    span_s = span_ns * 1e-9
    assert span_s > 1.0
    probe = Probe(ros_node, ['/slider/state'], replay_bag.message_class)
    proc = _replay(small_bag, domain_id, '--rate', '1.0', '--topics', 'slider/state')
    _finish(proc, timeout_s=60.0 + span_s)
    wait_until(lambda: probe.count() >= N + 1, 20.0, what='states')
    with probe.lock:
        times = probe.times['/slider/state']
        assert probe.got['/slider/state'] == expected['/slider/state']
    received_span = times[-1] - times[0]
    states_span = WALL_S   # the bag's states: N + 1 receive times WALL_S / N apart
    assert 0.7 * states_span < received_span < 3.0 * states_span + 2.0


def test_bad_path_exits_1(tmp_path: Path, domain_id: int) -> None:
    proc = _replay(tmp_path / 'nope', domain_id)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and 'does not exist' in err and 'Traceback' not in err


def test_run_folder_skips_a_truncated_bag(small_bag: Path, domain_id: int, ros_node,
                                          replay_bag: ModuleType) -> None:
    """A run folder: trials in order, an unreadable bag named and skipped."""
    run = small_bag.parents[1]
    bad = run / 'bags' / 'trial_0004'
    write_trial_bag(bad, 4, np.zeros(N), np.zeros(N), DT)
    mcap = next(bad.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size // 2])
    expected, _ = _bag_messages(small_bag)
    probe = Probe(ros_node, ['/slider/state'], replay_bag.message_class)
    proc = _replay(run, domain_id, '--rate', '0', '--topics', 'slider/state')
    err = _finish(proc)
    assert 'trial_0004' in err and 'skipping unreadable bag' in err
    wait_until(lambda: probe.count() >= N + 1, 20.0, what='states')
    with probe.lock:
        assert probe.got['/slider/state'] == expected['/slider/state']


def test_ctrl_c_stops_cleanly(small_bag: Path, domain_id: int, ros_node,
                              replay_bag: ModuleType) -> None:
    import signal
    probe = Probe(ros_node, ['/slider/state'], replay_bag.message_class)
    proc = _replay(small_bag, domain_id, '--rate', '0.02', '--topics', 'slider/state')
    # Interrupt once it is publishing (the bag lasts 75 s at this rate).
    wait_until(lambda: probe.count() >= 2 or proc.poll() is not None, 30.0,
               what='the replay to publish')
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert 'interrupted after' in err and 'Traceback' not in err
