"""Does the reference start where the plant starts? (the orchestrator's start-up check
and the summary's start-error split; the rules live in
:func:`trajectory_server.profiles.start_from_rest_problems` and
:func:`ilc_controller.metrics.start_split`).

The plant starts every trial at rest at slider_sim's ``initial_position_m``. A
reference that starts elsewhere or moving leaves an error at the start of every trial
that no learning removes; summary.json says how large it is, per trial
(``start_error``), next to the error over the rest of the trial.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ['check_reference_start', 'start_error_row', 'start_summary']


def check_reference_start(ref: Any, slider_params: Mapping[str, Any],
                          console: Any = None) -> dict[str, Any]:
    """Compare each joint's r(0), ṙ(0), r̈(0) of ``ref`` (dt, (n_joints, N) position,
    velocity, acceleration arrays, ``joint_names``) with the plant's initial state (at
    rest at that joint's ``initial_position_m`` of ``slider_params``, default 0 m);
    print a warning on ``console`` if they differ. Returns summary.json's
    ``reference_start`` (the first joint's figures; ``joints``: every joint's).
    """
    from ilc_motion_common.params import joint_values
    from trajectory_server.profiles import start_from_rest_problems
    position, velocity, acceleration = (np.atleast_2d(np.asarray(a, dtype=float))
                                        for a in (ref.position, ref.velocity, ref.acceleration))
    names = tuple(getattr(ref, 'joint_names', ())) or tuple(
        f'joint {j}' for j in range(position.shape[0]))
    joints: dict[str, dict[str, Any]] = {}
    for j, name in enumerate(names):
        values: dict[str, Any] = joint_values(slider_params, name)
        x0 = float(values.get('initial_position_m', 0.0))
        r0, v0, a0 = float(position[j, 0]), float(velocity[j, 0]), float(acceleration[j, 0])
        problems = start_from_rest_problems(r0, v0, a0, x0)
        if len(names) > 1:
            problems = [f'{name}: {p}' for p in problems]
        joints[name] = {'position_m': r0, 'velocity_mps': v0, 'acceleration_mps2': a0,
                        'plant_initial_position_m': x0, 'at_rest': not problems,
                        'problems': problems}
    problems = [p for row in joints.values() for p in row['problems']]
    if problems and console is not None:
        from rich.markup import escape
        console.print("[yellow]warning: the reference does not start at the plant's initial "
                      'state (at rest at initial_position_m): '
                      + escape('; '.join(problems))
                      + '. The error at the start of every trial cannot be learned; '
                      'summary.json "start_error" says how large it is.[/]')
    first = joints[names[0]]
    out = {**first, 'at_rest': not problems, 'problems': problems}
    if len(names) > 1:
        out['joints'] = joints
    return out


def start_error_row(k: int, r: np.ndarray, y: np.ndarray, dt: float) -> dict[str, Any]:
    """summary.json ``start_error`` row of trial k: max|e| over the first
    ``START_WINDOW_S`` of the trial and max|e|, RMS over the rest [m].
    """
    from ilc_controller.metrics import start_split
    s = start_split(r, y, dt)
    return {'k': int(k), **s._asdict()}


def start_summary(reference_start: dict[str, Any] | None, start_errors: Mapping[int, Any],
                  results: Any) -> dict[str, Any]:
    """summary.json's ``reference_start`` and ``start_error`` (the rows of the trials in
    ``results``, objects with ``k``, in their order).
    """
    return {'reference_start': reference_start,
            'start_error': [start_errors[res.k] for res in results if res.k in start_errors]}
