"""What the orchestrator prints: the progress table (one line per trial) and faults."""
from __future__ import annotations

from typing import Any

from rich.markup import escape


def print_progress_header(console: Any) -> None:
    """The column titles of the progress table."""
    console.print(escape(f'{"k":>3} {"phase":>5.5} {"max|e| [m]":>11} {"RMS [m]":>11} '
                         f'{"eps=sum|e| [m]":>14} {"wall [s]":>8} '
                         f'{"states":>7} {"cmds":>6}'), style='bold')


def print_progress(console: Any, res: Any) -> None:
    """One progress line of a :class:`ilc_motion.run_folder.TrialResult`: phase, errors
    [m], wall time [s], recorded states and commands.
    """
    rec = '' if res.states_recorded is None else \
        f' {res.states_recorded:>7d} {res.commands_recorded:>6d}'
    timing = '' if res.commands_late is None else \
        (f'  commands late {res.commands_late}, missing {res.commands_missing}, '
         f'latency p99 {res.latency_p99_s * 1e3:.3f} ms')
    joints = res.max_abs_error_per_joint_m
    per_joint = '' if len(joints) < 2 else \
        '  max|e| ' + ', '.join(f'{name} {value:.3e}' for name, value in joints.items())
    console.print(f'{res.k:>3d} {res.phase.upper():>5.5} {res.max_abs_error_m:>11.3e} '
                  f'{res.rms_error_m:>11.3e} '
                  f'{res.sum_abs_error_m:>14.4e} {res.trial_wall_s:>8.2f}{rec}{per_joint}'
                  f'{timing}')


def print_fault(console: Any, entry: dict[str, Any]) -> None:
    """A fault event (an ``events`` entry of summary.json), in yellow."""
    node, detail = entry['node'], entry['detail']
    who = f' {node}' if node else ''
    console.print(f'[yellow]fault: {entry["event"]}{escape(who)} (trial {entry["trial"]})'
                  + (f': {escape(detail)}' if detail else '') + '[/]')
