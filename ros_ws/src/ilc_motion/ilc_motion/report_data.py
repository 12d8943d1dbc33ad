"""What the report knows of a run: its trials read from the bags (:class:`TrialResult`),
the run folder's metadata (:class:`RunData`), the paper's figures and the number
formats the report's text and figures share.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import bags

__all__ = ['PAPER', 'LFFC_PARAMETERS', 'DEFAULT_DISTURBANCE_S', 'PARAM_UNITS', 'ReportError',
           'BadBag', 'LffcParameters', 'TrialResult', 'RunData', 'sci', 'fmt', 'node_param',
           'short_error']

LFFC_PARAMETERS = bags.LFFC_PARAMETERS

#: The paper's figures (section 5) [m].
PAPER = {'pd_peak_m': 7e-3, 'lffc_peak_m': 3e-3, 'ilc_peak_m': 2e-4}
DEFAULT_DISTURBANCE_S = 8.0
PARAM_UNITS = {'a_m': 'A·s²/m', 'b_m': 'A·s/m', 'c_m': 'A', 'd_m': 'A'}


class ReportError(Exception):
    """The run folder cannot be reported on (message says why)."""


@dataclass(frozen=True)
class BadBag:
    """A trial bag that could not be read: directory and reason."""

    path: Path
    reason: str


@dataclass(frozen=True)
class LffcParameters:
    """``lffc/parameters`` messages: trial time t [s] (receive time mapped onto the
    states' stamps), names (a_m, b_m, c_m, d_m), values M × 4 (A·s²/m, A·s/m, A, A).
    """

    t: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray


@dataclass
class TrialResult:
    """One trial, from its bag: t [s] (N values), r, y, e [m] as (n_joints, N) arrays
    (row j = ``joint_names[j]``), figures over every joint [m] and per joint
    (``joint_max_abs_error_m``), message counts.
    """

    k: int
    bag: Path
    phase: str
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    e: np.ndarray
    max_abs_error_m: float
    rms_error_m: float
    sum_abs_error_m: float
    states: int
    commands: int
    lffc: LffcParameters | None = None
    signals: dict[str, np.ndarray] | None = None
    notes: list[str] = field(default_factory=list)
    source: str = 'states'  # where e came from: 'states' (+ reference) or 'trial data'
    timing: Any = None      # wall-clock plant: the trial's CommandTiming (None: lockstep)
    joint_names: tuple[str, ...] = ()
    joint_max_abs_error_m: tuple[float, ...] = ()

    def rows(self) -> list[tuple[str, int]]:
        """(label suffix, row) of each joint: '' for the only joint, ' (name)' else."""
        n = int(np.shape(self.e)[0])
        if n == 1:
            return [('', 0)]
        names = self.joint_names or tuple(f'joint {j}' for j in range(n))
        return [(f' ({names[j]})', j) for j in range(n)]


@dataclass
class RunData:
    """A run folder's readable trials (by k), unreadable bags and optional metadata."""

    run_dir: Path
    trials: list[TrialResult]
    bad: list[BadBag]
    params: dict[str, Any] | None
    summary: dict[str, Any] | None
    disturbance_start_s: float
    disturbance_source: str
    warnings: list[str] = field(default_factory=list)

    def of_phase(self, phase: str) -> list[TrialResult]:
        return [t for t in self.trials if t.phase == phase]

    @property
    def is_paper(self) -> bool:
        """The run is the paper's experiment (params.yaml ``paper_setup.is_paper``,
        written by the orchestrator): only then are its figures judged against the
        paper's. Without that record (no params.yaml, another tool) they are not.
        """
        setup = self.params.get('paper_setup') if isinstance(self.params, dict) else None
        return isinstance(setup, dict) and setup.get('is_paper') is True

    @property
    def paper_differences(self) -> list[str]:
        """What makes the run differ from the paper's experiment (params.yaml)."""
        setup = self.params.get('paper_setup') if isinstance(self.params, dict) else None
        diffs = setup.get('differences') if isinstance(setup, dict) else None
        return [str(d) for d in diffs] if isinstance(diffs, list) else []

    @property
    def name(self) -> str:
        for doc, keys in ((self.summary, ('name',)), (self.params, ('experiment', 'name'))):
            value: Any = doc
            for key in keys:
                value = value.get(key) if isinstance(value, dict) else None
            if isinstance(value, str) and value:
                return value
        return self.run_dir.name


def sci(x: float) -> str:
    """7e-03 -> 7e-3."""
    mant, _, exp = f'{x:.0e}'.partition('e')
    return f'{mant}e{int(exp)}'


def fmt(x: float | None) -> str:
    """A figure [m] as 1.234e-05, '—' for none or not finite."""
    return '—' if x is None or not math.isfinite(x) else f'{x:.3e}'


def node_param(params: dict[str, Any] | None, node: str, name: str) -> Any:
    """params.yaml ``nodes.<node>.<name>`` (or ``<node>.<name>`` at the top level)."""
    if not isinstance(params, dict):
        return None
    for base in (params.get('nodes'), params):
        if isinstance(base, dict) and isinstance(base.get(node), dict):
            if name in base[node]:
                return base[node][name]
    return None


def short_error(exc: BaseException) -> str:
    """``Type: first line of the message`` (at most 300 characters)."""
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0] if text else ""}'[:300]
