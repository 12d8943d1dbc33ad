"""The Foxglove layouts of docs/foxglove name only topics and fields that their run's bags hold.

Each layout has its run: ``ilc_layout.json`` the one-joint slider (the default
experiment), ``gantry_layout.json`` the two-axis gantry (scripts/config/gantry_xy.yaml,
joints gantry_x and gantry_y). A short run of each (2 s trials: PD, then one ILC
iteration) goes through the CLI; every message path of the layout is resolved on the
messages of its topic in those bags (deserialized with the bags' own schemas): the topic
must be recorded, every field and index must exist and end in numbers, and the series'
label must name what it plots (``'<signal> <joint>'``: the Signal's name and joint, the
JointState's name or the status' joint at that index), so a reordered trial data or a
renamed joint fails here, not in a user's Foxglove. Every joint of the run has its
reference, position, error and feed-forward series (:data:`PER_JOINT`).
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
FOXGLOVE = ROOT / 'docs' / 'foxglove'
#: layout file -> (the run's extra experiment flags, the run's joints)
RUNS: dict[str, tuple[list[str], list[str]]] = {
    'ilc_layout.json': ([], ['slider']),
    'gantry_layout.json': (['--config', str(ROOT / 'scripts' / 'config' / 'gantry_xy.yaml'),
                            '--composed'], ['gantry_x', 'gantry_y']),
}
#: the series every joint needs: reference, position, error, and Δu (the learner's next
#: ``du`` or the trial's applied ``u_ff``)
PER_JOINT = (('r',), ('y',), ('e',), ('du', 'u_ff'))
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
    elif hasattr(msg, 'joint_names') and steps[-1][0] == 'index':
        assert msg.joint_names[steps[-1][1]] == joint, (
            f'{path}: joint {list(msg.joint_names)}, label {label!r}')
    elif hasattr(msg, 'joint_names'):
        assert list(msg.joint_names) == [joint], f'{path}: joints {list(msg.joint_names)}'


def test_every_layout_has_its_run_and_every_joint_its_series() -> None:
    assert sorted(p.name for p in FOXGLOVE.glob('*.json')) == sorted(RUNS)
    for name, (_, joints) in RUNS.items():
        labels = {tuple(label.split()) for _, label in layout_paths(
            json.loads((FOXGLOVE / name).read_text(encoding='utf-8')))}
        missing = [f'{"/".join(what)} {joint}' for joint in joints for what in PER_JOINT
                   if not any((w, joint) in labels for w in what)]
        assert not missing, f'{name} lacks the series {missing}'


@pytest.fixture(scope='module', params=sorted(RUNS))
def layout_and_bags(request: pytest.FixtureRequest,
                    tmp_path_factory: pytest.TempPathFactory) -> tuple[str, list[Path]]:
    """A layout and the trial bags of a 2 s run of its experiment: trial 0 PD, trial 1 ILC."""
    pytest.importorskip('rclpy')
    flags, _ = RUNS[request.param]
    run = tmp_path_factory.mktemp('foxglove') / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', COLUMNS='1000')
    env.pop('ROS_STATIC_PEERS', None)
    proc = subprocess.run(
        [sys.executable, str(ROOT / 'scripts' / 'run_experiment.py'), *flags,
         '--iterations', '1', '--lffc-trials', '0', '--no-report', '--run-dir', str(run),
         '--set', 'trajectory_server.duration_s=2.0',
         '--set', 'slider_sim.disturbance_start_s=1.5'],
        env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f'experiment failed:\n{proc.stdout}\n{proc.stderr}'
    found = sorted((run / 'bags').glob('trial_*'))
    assert len(found) == 2, found
    return request.param, found


def test_every_topic_and_field_of_the_layout_is_in_the_bags(
        layout_and_bags: tuple[str, list[Path]]) -> None:
    from ilc_motion.bags import open_bag
    name, bags = layout_and_bags
    opened = [open_bag(b) for b in bags]
    paths = layout_paths(json.loads((FOXGLOVE / name).read_text(encoding='utf-8')))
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
