"""docs/foxglove/ilc_layout.json names only topics and fields that a recorded run's bags hold.

A short experiment (2 s trials: PD, then one ILC iteration) runs through the CLI; every
message path of the layout is resolved on the messages of its topic in those bags
(deserialized with the bags' own schemas): the topic must be recorded, every field and
index must exist and end in numbers, and the series' label must name what it plots
(``'<signal> <joint>'``: the Signal's name and joint, or the JointState's name at that
index), so a reordered trial data or a renamed joint fails here, not in a user's Foxglove.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[5]
LAYOUT = ROOT / 'docs' / 'foxglove' / 'ilc_layout.json'
_STEP = re.compile(r'\.([A-Za-z_]\w*)|\[(-?\d+)?(:)?(-?\d+)?\]')


def layout_paths(layout: dict[str, Any]) -> list[tuple[str, str]]:
    """(message path, label) of every Plot series and every RawMessages panel."""
    out = []
    for panel, config in layout['configById'].items():
        for s in config.get('paths', []):
            out.append((s['value'], s.get('label', '')))
        if panel.startswith('RawMessages!'):
            out.append((config['topicPath'], ''))
    return out


def split_path(path: str) -> tuple[str, list[tuple[str, Any]]]:
    """'/a/b.f[0].g[:]' → ('/a/b', [('field', 'f'), ('index', 0), ('field', 'g'), ...])."""
    dot = path.find('.')
    topic, rest = (path, '') if dot < 0 else (path[:dot], path[dot:])
    steps: list[tuple[str, Any]] = []
    pos = 0
    while pos < len(rest):
        m = _STEP.match(rest, pos)
        assert m, f'{path}: cannot parse {rest[pos:]!r}'
        if m.group(1):
            steps.append(('field', m.group(1)))
        elif m.group(3):
            steps.append(('slice', (m.group(2), m.group(4))))
        else:
            steps.append(('index', int(m.group(2))))
        pos = m.end()
    return topic, steps


def resolve(msg: Any, steps: list[tuple[str, Any]], path: str) -> list[Any]:
    """The values ``steps`` reach in ``msg`` (a slice gives several); fails on a missing one."""
    values = [msg]
    for kind, arg in steps:
        nxt: list[Any] = []
        for v in values:
            if kind == 'field':
                assert hasattr(v, arg), f'{path}: {type(v).__name__} has no field {arg!r}'
                nxt.append(getattr(v, arg))
            elif kind == 'index':
                assert len(v) > abs(arg), f'{path}: index {arg} of {len(v)} elements'
                nxt.append(v[arg])
            else:
                lo, hi = (None if a is None else int(a) for a in arg)
                nxt.extend(list(v)[lo:None if hi is None else hi + 1])  # Foxglove: inclusive
        values = nxt
    return values


def check_label(path: str, label: str, msg: Any, steps: list[tuple[str, Any]]) -> None:
    """The label names what the path plots: a Signal's name and joint, a JointState's joint."""
    parts = label.split()
    if len(parts) != 2:
        return
    what, joint = parts
    if steps[:2] and steps[0] == ('field', 'signals') and steps[1][0] == 'index':
        signal = msg.signals[steps[1][1]]
        assert (signal.name, signal.joint) == (what, joint), (
            f'{path} plots {signal.name!r} of {signal.joint!r}, labelled {label!r}')
    elif hasattr(msg, 'name') and steps[-1][0] == 'index':
        assert msg.name[steps[-1][1]] == joint, f'{path}: joint {msg.name!r}, label {label!r}'
    elif hasattr(msg, 'joint_names'):
        assert list(msg.joint_names) == [joint], f'{path}: joints {list(msg.joint_names)}'


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The trial bags of a 2 s run: trial 0 PD, trial 1 ILC."""
    pytest.importorskip('rclpy')
    run = tmp_path_factory.mktemp('foxglove') / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', COLUMNS='1000')
    env.pop('ROS_STATIC_PEERS', None)
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), '--iterations', '1',
         '--lffc-trials', '0', '--no-report', '--run-dir', str(run),
         '--set', 'trajectory_server.duration_s=2.0',
         '--set', 'slider_sim.disturbance_start_s=1.5'],
        env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f'experiment failed:\n{proc.stdout}\n{proc.stderr}'
    found = sorted((run / 'bags').glob('trial_*'))
    assert len(found) == 2, found
    return found


def test_every_topic_and_field_of_the_layout_is_in_the_bags(bags: list[Path]) -> None:
    from ilc_motion.bags import open_bag
    opened = [open_bag(b) for b in bags]
    paths = layout_paths(json.loads(LAYOUT.read_text(encoding='utf-8')))
    assert len(paths) >= 8, paths
    for path, label in paths:
        topic, steps = split_path(path)
        messages = [m for bag in opened if topic in bag.msgtypes
                    for _, m in bag.messages(topic)]
        assert messages, f'{path}: topic {topic} has no message in {[str(b) for b in bags]}'
        msg = messages[-1]
        values = resolve(msg, steps, path)
        if steps:
            assert values and all(isinstance(v, (int, float)) for v in values), (
                f'{path}: not numbers ({type(values[0]).__name__ if values else "nothing"})')
            check_label(path, label, msg, steps)
