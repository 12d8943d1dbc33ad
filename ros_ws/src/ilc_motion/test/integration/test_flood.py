"""A foreign flood from outside the graph (issue 24, item 3): a process of its own
(:class:`ilc_motion.flood.FloodProcess`, no graph key) sends 1,000 untagged messages a
second on every input topic of the graph from trial 1's start to trial 2's end of the
short experiment of test_orchestrator_faults (1 s trials, here 3): every figure equals
the quiet run's, no trial is rerun, every bag is complete, and no flooded trial takes
more than 10 times (plus 2 s) its quiet time. The one event allowed is a resent
trial/start (the genuine start can wait behind the foreign ones in the nodes' readers
longer than ``start_resend_s``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

pytest.importorskip('rclpy')

from ilc_motion.orchestrator import Orchestrator  # noqa: E402
from test_orchestrator_faults import run_in_process, summary  # noqa: E402

ITERATIONS = 2          # trials 0..2
RATE_HZ = 1000.0
SLOWER_AT_MOST = 10.0   # a flooded trial's wall time over the quiet one's, plus 2 s


def _figures(run: Path) -> dict[int, Any]:
    return {row['k']: (row['max_abs_error_m'], row['rms_error_m'], row['sum_abs_error_m'],
                       row['bag_complete'], row['states_distinct'])
            for row in summary(run)['trials']}


def test_a_flood_without_the_key_changes_no_figure(tmp_path: Path) -> None:
    from ilc_motion.flood import FloodProcess
    state: dict[str, Any] = {}

    def on_event(event: str, k: int, orch: Orchestrator) -> None:
        if event == 'trial_started' and k == 0 and 'flood' not in state:   # it matches meanwhile
            state['flood'] = FloodProcess(orch._lease.domain_id, RATE_HZ)
        elif event == 'trial_started' and k == 1 and 'started' not in state:
            state['started'] = state['flood'].start()
        elif event == 'trial_done' and k == 2 and 'flood' in state:
            state['flood'].stop()

    quiet = run_in_process(tmp_path / 'quiet', iterations=ITERATIONS)
    try:
        flooded = run_in_process(tmp_path / 'flooded', on_event, iterations=ITERATIONS)
    finally:
        if 'flood' in state:
            state['flood'].close()
    sent = state['flood'].sent
    print('flood: messages sent per topic', sent, 'in', round(state['flood'].span_s, 1), 's')
    # it did reach the graph: every topic got hundreds of messages a second
    assert min(sent.values()) >= 0.3 * RATE_HZ * state['flood'].span_s > 0, sent
    refused = sum(row['messages_refused'] or 0 for row in summary(tmp_path / 'flooded')['trials'])
    assert refused > 0
    assert not quiet.events and not quiet.trial_reruns
    # a start that waits behind the flood in the nodes' readers past start_resend_s is
    # sent again (seen in CI, load ~2): the one event a flood may cause; never a rerun
    assert not flooded.trial_reruns, flooded.trial_reruns
    assert all(e['event'] == 'trial_start_resent' for e in flooded.events), flooded.events
    assert not flooded.incomplete_bags and not flooded.aborted_bags
    assert _figures(tmp_path / 'flooded') == _figures(tmp_path / 'quiet')
    assert all(row[3] for row in _figures(tmp_path / 'flooded').values())
    times = {row['k']: row['trial_wall_s'] for row in summary(tmp_path / 'quiet')['trials']}
    walls = {row['k']: row['trial_wall_s'] for row in summary(tmp_path / 'flooded')['trials']}
    print('trial wall time quiet / flooded [s]:',
          {k: (round(times[k], 2), round(wall, 2)) for k, wall in walls.items()})
    # a loose bound for a shared CI machine (the goal is 2x): the nodes' cost per foreign
    # message must stay small (deserializing each one made the flooded trials 30-35x slower)
    assert all(wall <= SLOWER_AT_MOST * times[k] + 2.0 for k, wall in walls.items()), walls
