"""Errors of an experiment run (exit codes: scripts/run_experiment.py, docs/ERRORS.md)."""
from __future__ import annotations

from pathlib import Path


class DesignRefused(RuntimeError):
    """The convergence analysis flagged the ILC design and design_check is 'refuse'."""


class SettingsRefused(DesignRefused):
    """Law settings that cannot work on this sample time, trial and loop
    (:mod:`ilc_motion.settings_gate`), refused before any node starts. ``lines``: one
    refusal each (``<setting> = <value> must be <bound> (try <value>)``).
    """

    def __init__(self, lines: list[str]) -> None:
        super().__init__('\n'.join(lines))
        self.lines = list(lines)


class ExperimentError(RuntimeError):
    """The experiment failed (a node died or stalled, data was lost, bad config)."""


class NodeDied(ExperimentError):
    """A node process exited. Attributes: ``name`` (node), ``code`` (exit code,
    negative = killed by that signal), ``log_tail`` (last lines of its log).
    """

    def __init__(self, name: str, code: int, log_path: Path, log_tail: str) -> None:
        super().__init__(f'node {name} exited with code {code}; last lines of {log_path}:\n'
                         + log_tail)
        self.name = name
        self.code = code
        self.log_tail = log_tail


class Rerun(Exception):
    """Internal: go back and run trial ``k`` (again)."""

    def __init__(self, k: int, reason: str) -> None:
        super().__init__(reason)
        self.k = k
        self.reason = reason


class DiskFull(ExperimentError):
    """The run folder's disk is full (ENOSPC), or too small for the run before it
    starts: the run stops, exit code 5; ``str()`` is the one line to print.
    """
