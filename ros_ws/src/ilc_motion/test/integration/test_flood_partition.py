"""A foreign flood against a graph in its own DDS partition (experiment setting
``dds_partition``, :mod:`ilc_motion.dds_partition`; issue 24, item 3): a flood of 1,000
untagged messages a second on every input topic from outside the partition sees the
graph's readers but matches none of them, so no node of the graph receives one (the
recorder refuses nothing in trial 1, flooded from outside alone); a flood that joins
the partition (trial 2) is matched and refused by the graph key. Every figure equals
the quiet run's and nothing is rerun. The runs are in a child process
(partition_flood_child.py): Fast DDS reads its profile once per process, and this one
has made ROS contexts of its own.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from test_orchestrator_faults import summary  # noqa: E402

RATE_HZ = 1000.0
CHILD = Path(__file__).with_name('partition_flood_child.py')


def _figures(run: Path) -> dict[int, tuple]:
    return {row['k']: (row['max_abs_error_m'], row['rms_error_m'], row['bag_complete'])
            for row in summary(run)['trials']}


def test_a_flood_outside_the_partition_reaches_no_reader(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    done = subprocess.run([sys.executable, str(CHILD), str(tmp_path), 'ilc_test', str(RATE_HZ)],
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    outside, inside = out['floods']['outside'], out['floods']['inside']
    print('outside', outside, '\ninside', inside)
    for flood in (outside, inside):   # both reached the domain at hundreds a second
        assert min(flood['sent'].values()) >= 0.3 * RATE_HZ * flood['span_s'] > 0, flood
    assert outside['span_s'] >= 1.0    # over trials 1 and 2 (1 s each in lockstep)
    # outside: the graph's readers are seen (same domain), none is matched
    assert all(graph >= 1 and matched == 0 for graph, matched in outside['readers'].values())
    assert all(matched >= 1 for _graph, matched in inside['readers'].values())
    refused = {row['k']: row['messages_refused'] for row in summary(tmp_path / 'flooded')['trials']}
    assert refused[1] == 0 and refused[2] > 0, refused
    assert (tmp_path / 'flooded' / 'dds_partition.xml').is_file()
    assert not out['quiet']['events'] and not out['quiet']['reruns']
    assert not out['flooded']['reruns'] and not out['flooded']['incomplete']
    assert all(e['event'] == 'trial_start_resent' for e in out['flooded']['events'])
    assert _figures(tmp_path / 'flooded') == _figures(tmp_path / 'quiet')
