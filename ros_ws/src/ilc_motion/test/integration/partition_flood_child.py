#!/usr/bin/env python3
"""The child of test_flood_partition.py, a process of its own (Fast DDS reads its XML
profile once per process, at its first participant): the short experiment of
test_orchestrator_faults twice in DDS partition PARTITION, quiet, then with two floods of
untagged messages (:class:`ilc_motion.flood.FloodProcess`, RATE_HZ on every input topic):
one from outside the partition over trials 1 and 2, one that joins the partition over
trial 2.
Prints one JSON line: each run's events and reruns, each flood's report.

    partition_flood_child.py RUN_DIR PARTITION RATE_HZ
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from test_orchestrator_faults import run_in_process

ITERATIONS = 2   # trials 0..2


def main(run_dir: Path, partition: str, rate_hz: float) -> dict[str, Any]:
    from ilc_motion.flood import FloodProcess
    floods: dict[str, FloodProcess] = {}
    done: set[tuple[str, int]] = set()

    def on_event(event: str, k: int, orch: Any) -> None:
        if (event, k) in done:
            return
        done.add((event, k))
        if event == 'trial_started' and k == 0:   # they match (or not) meanwhile
            domain = orch._lease.domain_id
            floods['outside'] = FloodProcess(domain, rate_hz, match_timeout_s=0.0,
                                             require_match=False)
            floods['inside'] = FloodProcess(domain, rate_hz, in_partition=True)
        elif event == 'trial_started' and k in (1, 2):
            floods['outside' if k == 1 else 'inside'].start()
        elif event == 'trial_done' and k == 2:
            floods['inside'].stop()
            floods['outside'].stop()

    quiet = run_in_process(run_dir / 'quiet', iterations=ITERATIONS, dds_partition=partition)
    try:
        flooded = run_in_process(run_dir / 'flooded', on_event, iterations=ITERATIONS,
                                 dds_partition=partition)
    finally:
        for flood in floods.values():
            flood.close()
    return {'quiet': {'events': quiet.events, 'reruns': quiet.trial_reruns},
            'flooded': {'events': flooded.events, 'reruns': flooded.trial_reruns,
                        'incomplete': flooded.incomplete_bags},
            'floods': {name: {'sent': f.sent, 'span_s': f.span_s, 'readers': f.readers}
                       for name, f in floods.items()}}


if __name__ == '__main__':
    print(json.dumps(main(Path(sys.argv[1]), sys.argv[2], float(sys.argv[3]))), flush=True)
