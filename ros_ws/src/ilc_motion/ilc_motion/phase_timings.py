"""How long each phase of a run took [s].

Printed at the end of ``make run`` (just before the report's path) and kept in
summary.json under ``phase_timings_s``:

- ``setup``: the set-up steps make ran for this ``make run`` (``venv``: the venv and
  its wheels, ``build``: the colcon build), each timed by its Makefile recipe, which
  appends ``<make id> <step> <nanoseconds>`` to the file named by ``ILC_SETUP_TIMES``;
  ``make run`` passes its id in ``ILC_MAKE_ID``. ``{}`` when make had nothing to do,
  absent when the run was not started by make.
- ``start``: node processes started -> graph ready (the design check runs meanwhile).
- ``trials``: graph ready -> the last trial's result.
- ``report``: building report.md and its figures from the bags.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

#: summary.json's key for the phase timings.
PHASE_TIMINGS_KEY = 'phase_timings_s'
#: Environment: the file the Makefile's set-up recipes append their times to, and the
#: id of the ``make`` that runs the experiment.
SETUP_TIMES_ENV = 'ILC_SETUP_TIMES'
MAKE_ID_ENV = 'ILC_MAKE_ID'
#: Set-up steps as the Makefile names them -> how they are printed.
SETUP_STEPS = {'venv': 'venv', 'build': 'colcon build'}


def make_setup_seconds(environ: Mapping[str, str] | None = None) -> dict[str, float] | None:
    """The set-up steps the calling ``make`` ran, ``{step: seconds}`` (``{}``: nothing
    to do); None when the run was not started by ``make run``.
    """
    env = os.environ if environ is None else environ
    path, make_id = env.get(SETUP_TIMES_ENV), env.get(MAKE_ID_ENV)
    if not path or not make_id:
        return None
    out: dict[str, float] = {}
    try:
        lines = Path(path).read_text().splitlines()
    except OSError:
        return out  # no set-up recipe has ever run here
    for line in lines:
        fields = line.split()
        if len(fields) == 3 and fields[0] == make_id and fields[2].isdigit():
            out[fields[1]] = out.get(fields[1], 0.0) + int(fields[2]) * 1e-9
    return out


def phase_line(timings: Mapping[str, Any]) -> str:
    """One line: ``time per phase: set-up ..., start ..., trials ..., report ...``."""
    parts = []
    setup = timings.get('setup')
    if setup is None:
        parts.append('set-up not run by make')
    elif not setup:
        parts.append('set-up 0 s (nothing to do)')
    else:
        steps = ', '.join(f'{SETUP_STEPS.get(step, step)} {s:.1f} s' for step, s in setup.items())
        parts.append(f'set-up {sum(setup.values()):.1f} s ({steps})')
    labels = {'start': 'start {:.1f} s (processes -> graph ready)', 'trials': 'trials {:.1f} s',
              'report': 'report {:.1f} s'}
    for key, label in labels.items():
        value = timings.get(key)
        parts.append(label.format(value) if value is not None else f'{key} -')
    return 'time per phase: ' + ', '.join(parts)


def add_to_summary(run_dir: Path, extra: Mapping[str, Any]) -> dict[str, Any]:
    """Merge ``extra`` (``setup``, ``report``) into summary.json's phase timings (the
    orchestrator wrote ``start`` and ``trials``); returns the merged timings. Without a
    summary.json (no trial finished) nothing is written.
    """
    path = Path(run_dir) / 'summary.json'
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return dict(extra)
    timings = {**doc.get(PHASE_TIMINGS_KEY, {}), **extra}
    doc[PHASE_TIMINGS_KEY] = timings
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(doc, indent=2))
    os.replace(tmp, path)
    return timings
