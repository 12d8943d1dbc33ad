"""Markdown + PNG report of a run folder, computed from its trial bags only.

``build_report(run_dir, out_dir)`` reads ``<run>/bags/trial_*`` (rosbag2 MCAP, via
:mod:`ilc_motion.bags`; no ROS needed), computes the tracking error of every trial
from the standard messages (state stamps matched to reference samples,
:func:`ilc_motion.bags.error_from_bag`) and writes ``report.md`` with the
counterparts of the paper's Figs 6-9:

- ``fig6_pd_only.png``: PD-only trial, r and y vs t, e vs t;
- ``fig7_lffc_pd.png`` (+ ``fig7b_lffc_parameters.png``): LFFC + PD trial, if any;
- ``fig8_ilc.png``: last ILC iteration's y over r, and ε = Σ|r − y| per iteration;
- ``fig9_last_iteration_error.png``: last iteration's e vs t, disturbance marked;
- ``learning_curve.png``: max|e| and RMS per iteration (log scale);

plus the paper-vs-measured table (pass/fail) and the per-trial table. The table
judges the run against the paper only when the run is the paper's experiment
(params.yaml ``paper_setup.is_paper``, written by the orchestrator: name, iterations
and every node parameter as in scripts/config/default_experiment.yaml); any other run
gets its measured figures and the differences, without PASS/FAIL or paper bounds.
``params.yaml`` and ``summary.json`` are optional: labels, phases of bags without
trial data, the
disturbance start and the ideal LFFC parameters come from them when present.

Phase of a trial: the ``phase`` of its bag's ``ilc/trial_data`` (the experiment
plan's, sent in ``trial/start`` and echoed by the controller); a bag without trial
data takes the ``phase`` of its summary.json row, else ``lffc`` if it has
``lffc/parameters``, else ``pd`` for trial 0 and ``ilc`` after (noted as a guess).

Added here because :mod:`ilc_motion.bags` lacks it: :func:`read_lffc_parameters`.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from ilc_motion_common.array_codec import PHASE_NAMES, lffc_parameter_values

from . import bags

__all__ = ['PAPER', 'LFFC_PARAMETERS', 'ReportError', 'BadBag', 'LffcParameters',
           'TrialResult', 'RunData', 'read_lffc_parameters', 'analyse_bag', 'load_run',
           'paper_comparison', 'build_report', 'main']

LFFC_PARAMETERS = bags.LFFC_PARAMETERS
#: What the report reads of a bag (slider/command only by its count in the index).
_REPORT_TOPICS = (bags.TRIAL_START, bags.REFERENCE, bags.SLIDER_STATE, bags.TRIAL_DATA,
                  bags.FEEDFORWARD, LFFC_PARAMETERS, bags.COMMAND_TIMING)

#: The paper's figures (section 5) [m].
PAPER = {'pd_peak_m': 7e-3, 'lffc_peak_m': 3e-3, 'ilc_peak_m': 2e-4}
DEFAULT_DISTURBANCE_S = 8.0
PARAM_UNITS = {'a_m': 'A·s²/m', 'b_m': 'A·s/m', 'c_m': 'A', 'd_m': 'A'}
#: Marker colour of each phase in the figures (EXCITATION: the model-free law's extra
#: trials, which the ILC figures and figures of merit leave out).
PHASE_COLORS = {'pd': 'tab:red', 'lffc': 'tab:orange', 'ilc': 'tab:blue',
                'excitation': 'tab:olive'}
#: Marker of each phase ('o' unless given).
PHASE_MARKERS = {'excitation': 'x'}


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


# -- reading ------------------------------------------------------------------------------

def read_lffc_parameters(path: bags.BagSource, state_receive_ns: np.ndarray | None = None,
                         state_t: np.ndarray | None = None) -> LffcParameters | None:
    """The ``lffc/parameters`` messages of a bag, or None if it has none.

    Each message's receive time is mapped onto trial time by interpolating the
    states' (receive time, stamp) pairs when given, else it is the time since the
    first message [s].
    """
    recv: list[int] = []
    rows: list[np.ndarray] = []
    names: tuple[str, ...] = ('a_m', 'b_m', 'c_m', 'd_m')
    for ts, msg in bags._messages(path, LFFC_PARAMETERS):
        recv.append(int(ts))
        rows.append(lffc_parameter_values(msg)[0])   # the first joint's
    if not rows:
        return None
    values = np.vstack(rows)
    recv_a = np.asarray(recv, dtype=np.float64)
    if state_receive_ns is not None and state_t is not None and state_t.size >= 2:
        t = np.interp(recv_a, state_receive_ns.astype(np.float64), state_t)
    else:
        t = (recv_a - recv_a[0]) * 1e-9
    return LffcParameters(t, names, values)


def _bag_index(path: Path) -> int | None:
    m = re.search(r'(\d+)$', path.name)
    return int(m.group(1)) if m else None


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0] if text else ""}'[:300]


def _check_bag_files(path: Path) -> None:
    if not (path / 'metadata.yaml').is_file():
        raise ReportError('metadata.yaml missing')
    if not any(path.glob('*.mcap')) and not any(path.glob('*.db3')):
        raise ReportError('no .mcap (or .db3) storage file')


def analyse_bag(path: Path | str, phase_override: dict[int, str] | None = None) -> TrialResult:
    """Read one trial bag and compute its error figures.

    Raises:
        ReportError, bags.BagError or a rosbags error: the bag is unreadable.
    """
    path = Path(path)
    _check_bag_files(path)
    bag = bags.open_bag(path, _REPORT_TOPICS)  # one pass; every reader below uses it
    counts = bags.topic_counts(bag)
    notes: list[str] = []
    signals = None
    k: int | None = None
    data_phase: str | None = None
    if counts.get(bags.TRIAL_DATA, 0):
        trial = bags.read_trial(bag)
        k, signals, data_phase = trial.trial, trial.signals, PHASE_NAMES[trial.phase]
    source = 'states'
    try:
        err = bags.error_from_bag(bag)
    except bags.BagError as exc:
        if signals is None or 'r' not in signals or 'y' not in signals:
            raise
        # the recorder lost states, but the controller's trial data is complete
        r, y = np.atleast_2d(signals['r']), np.atleast_2d(signals['y'])
        n = np.arange(r.shape[-1])
        t = signals['t'] if 't' in signals else n * bags.read_reference(bag).dt
        err = bags.ErrorData(n, t, r, y, r - y)
        source = 'trial data'
        notes.append(f'{str(exc).replace(f"{path}: ", "")}: error taken from ilc/trial_data')
    if source == 'states' and signals is not None and signals.get('e') is not None \
            and np.shape(signals['e'])[-1] == err.e.shape[-1]:
        diff = float(np.max(np.abs(signals['e'] - err.e)))
        if diff > 1e-9:
            notes.append(f'trial data e differs from the bag states by {diff:.2e} m')
    if k is None and counts.get(bags.TRIAL_START, 0):
        starts = bags.read_trial_start(bag)
        k = starts[-1] if starts else None
    if k is None:
        k = _bag_index(path)
    if k is None:
        raise ReportError('cannot tell the trial index (no trial data, trial/start or '
                          'trial_NNNN name)')

    lffc = None
    if counts.get(LFFC_PARAMETERS, 0):
        states = bags.read_states(bag)
        lffc = read_lffc_parameters(bag, states.receive_ns, states.t)
    # The phase: the trial data's (the experiment plan's, echoed by the controller);
    # without trial data the summary row's, else a guess from k (noted).
    if data_phase is not None:
        phase = data_phase
    elif phase_override and k in phase_override:
        phase = phase_override[k]
    elif lffc is not None:
        phase = 'lffc'
    else:
        phase = 'pd' if k == 0 else 'ilc'
        notes.append('no trial data in the bag: phase guessed from k')

    timing = bags.read_command_timing(bag).get(int(k)) \
        if counts.get(bags.COMMAND_TIMING, 0) else None
    from ilc_controller.metrics import joint_metrics, trial_metrics
    figures = trial_metrics(err.r, err.y)
    names = tuple(trial.joint_names) if signals is not None \
        else bags.read_reference(bag).joint_names
    return TrialResult(
        joint_names=names,
        joint_max_abs_error_m=tuple(m.max_abs_error_m for m in joint_metrics(err.r, err.y)),
        k=int(k), bag=path, phase=phase, t=err.t, r=err.r, y=err.y, e=err.e,
        max_abs_error_m=figures.max_abs_error_m, rms_error_m=figures.rms_error_m,
        sum_abs_error_m=figures.sum_abs_error_m,
        states=int(counts.get(bags.SLIDER_STATE, 0)),
        commands=int(counts.get(bags.SLIDER_COMMAND, 0)),
        lffc=lffc, signals=signals, notes=notes, source=source, timing=timing)


def _load_optional(path: Path, warnings: list[str]) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        with open(path) as handle:
            if path.suffix == '.json':
                doc = json.load(handle)
            else:
                import yaml
                doc = yaml.safe_load(handle)
    except Exception as exc:  # noqa: BLE001 - optional labels only
        warnings.append(f'{path.name} ignored ({_short(exc)})')
        return None
    return doc if isinstance(doc, dict) else None


def _node_param(params: dict[str, Any] | None, node: str, name: str) -> Any:
    """params.yaml ``nodes.<node>.<name>`` (or ``<node>.<name>`` at the top level)."""
    if not isinstance(params, dict):
        return None
    for base in (params.get('nodes'), params):
        if isinstance(base, dict) and isinstance(base.get(node), dict):
            if name in base[node]:
                return base[node][name]
    return None


def _phase_overrides(summary: dict[str, Any] | None) -> dict[int, str]:
    out: dict[int, str] = {}
    rows = summary.get('trials') if isinstance(summary, dict) else None
    for row in rows if isinstance(rows, list) else []:
        if isinstance(row, dict) and row.get('phase') and row.get('k') is not None:
            try:
                out[int(row['k'])] = str(row['phase']).lower()
            except (TypeError, ValueError):
                continue
    return out


def _find_bags(run_dir: Path) -> list[Path]:
    found = bags.trial_bags(run_dir)
    if not found:  # a folder of trial bags itself
        found = sorted(p for p in run_dir.glob('trial_*') if p.is_dir())
    if not found and (run_dir / 'metadata.yaml').is_file():  # a single bag
        found = [run_dir]
    return found


def _analyse_or_why(path: Path, overrides: dict[int, str]) -> tuple[TrialResult | None, str]:
    """(the trial, '') of a readable bag, (None, why not) of an unreadable one."""
    try:
        return analyse_bag(path, overrides), ''
    except Exception as exc:  # noqa: BLE001 - any unreadable bag is reported
        if isinstance(exc, (ReportError, bags.BagError)):
            return None, str(exc).replace(f'{path}: ', '')
        return None, _short(exc) + ' (truncated or corrupt bag?)'


def available_cpus() -> int:
    """CPUs this process may run on (its affinity), at least 1."""
    return max(1, len(os.sched_getaffinity(0)))


#: Bags holding fewer bytes than this in all are read in this process, whatever the
#: workers: starting a worker (~1 s of imports here) would cost more than it saves (32
#: MB: ~8 of the default 10 s trial bags, ~1 s of reading on one core here; at 33 MB two
#: workers gave 6.6 s against 7.2 s in one process, most of either fixed costs).
PARALLEL_MIN_BYTES = 32 * 1024 * 1024


class _Workers:
    """Up to ``workers`` worker processes for the report (none for ``workers`` < 2):
    bag reading is pure Python (~0.12 s per 10 s trial here, 32 bags ~4 s on one core)
    and each figure ~0.4 s of matplotlib. The processes start at the first use.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool: Any = None
        self._drawn: list[Any] = []

    def size_for(self, paths: Sequence[Path]) -> None:
        """No workers for bags of fewer than :data:`PARALLEL_MIN_BYTES` in all."""
        total = sum(f.stat().st_size for path in paths if path.is_dir()
                    for f in path.iterdir() if f.suffix in ('.mcap', '.db3'))
        if total < PARALLEL_MIN_BYTES:
            self.workers = 1

    def __enter__(self) -> _Workers:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=exc[0] is not None)

    def _executor(self) -> Any:
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor
            # spawn: a fresh interpreter per worker, never a fork of a caller with threads
            # (the orchestrator builds its report in-process; numpy's BLAS has threads)
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context('spawn'),
                                             initializer=_worker_ignores_sigint)
        return self._pool

    @staticmethod
    @contextlib.contextmanager
    def _died_is_report_error() -> Iterator[None]:
        """A worker that died (killed, crashed) is a ReportError of the report."""
        from concurrent.futures.process import BrokenProcessPool
        try:
            yield
        except BrokenProcessPool as exc:
            raise ReportError(f'a report worker process died ({exc}); workers=1 does the '
                              'work in this process') from exc

    def map(self, fn: Any, *iterables: Sequence[Any]) -> list[Any]:
        """[fn(*args) for args in zip(*iterables)], in order, on the workers."""
        if self.workers < 2 or len(iterables[0]) < 2:
            return [fn(*args) for args in zip(*iterables)]
        with self._died_is_report_error():
            return list(self._executor().map(fn, *iterables))

    def draw(self, figure: Any, *args: Any) -> None:
        """``figure(plt, *args)``: here without workers, else on one (:meth:`wait`)."""
        if self.workers < 2:
            figure(_plt(), *args)
        else:
            self._drawn.append(self._executor().submit(_draw, figure, *args))

    def wait(self) -> None:
        """Wait for every figure :meth:`draw` sent; a figure's error is raised here."""
        drawn, self._drawn = self._drawn, []
        with self._died_is_report_error():
            for future in drawn:
                future.result()


def _worker_ignores_sigint() -> None:
    """A worker leaves Ctrl-C (SIGINT to the whole process group) to its parent, which
    stops the pool after the tasks running finish (< 1 s each).
    """
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _draw(figure: Any, *args: Any) -> None:
    """A worker's figure: ``figure(plt, *args)`` (a module-level function of this module)."""
    figure(_plt(), *args)


def _with_trial(run: RunData, trial: TrialResult) -> RunData:
    """``run`` with only ``trial`` (what a figure of that trial needs, to a worker)."""
    return replace(run, trials=[trial], bad=[])


def load_run(run_dir: Path | str, log: Any = None, workers: int = 1) -> RunData:
    """Read every trial bag of a run folder; unreadable bags are collected, not fatal.

    ``workers`` > 1 reads the bags on that many processes (``multiprocessing`` spawn:
    a caller's script must guard its top level with ``if __name__ == '__main__':``, as
    build_report.py and run_experiment.py do) when they hold at least
    :data:`PARALLEL_MIN_BYTES`; the result is the same.

    Raises:
        ReportError: no folder, no bags, or no readable bag.
    """
    with _Workers(workers) as pool:
        return _load_run(run_dir, log, pool)


def _load_run(run_dir: Path | str, log: Any, pool: _Workers) -> RunData:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportError(f'run folder {run_dir} does not exist')
    paths = _find_bags(run_dir)
    if not paths:
        raise ReportError(f'no trial bags in {run_dir} (expected {run_dir}/bags/trial_NNNN/)')
    warnings: list[str] = []
    params = _load_optional(run_dir / 'params.yaml', warnings)
    summary = _load_optional(run_dir / 'summary.json', warnings)
    overrides = _phase_overrides(summary)
    trials: list[TrialResult] = []
    bad: list[BadBag] = []
    pool.size_for(paths)
    for path, (trial, reason) in zip(paths, pool.map(_analyse_or_why, paths,
                                                     [overrides] * len(paths))):
        if trial is not None:
            trials.append(trial)
            continue
        bad.append(BadBag(path, reason))
        if log:
            log(f'unreadable bag {path}: {reason}')
    if not trials:
        raise ReportError(f'none of the {len(paths)} bags in {run_dir} is readable: ' +
                          '; '.join(f'{b.path.name}: {b.reason}' for b in bad))
    seen: dict[int, TrialResult] = {}
    for trial in trials:
        if trial.k in seen:
            warnings.append(f'trial {trial.k} appears in {seen[trial.k].bag.name} and '
                            f'{trial.bag.name}: the later bag is used')
        seen[trial.k] = trial
    trials = [seen[k] for k in sorted(seen)]
    dist = _node_param(params, 'slider_sim', 'disturbance_start_s')
    if isinstance(dist, (int, float)) and math.isfinite(dist):
        start, source = float(dist), 'params.yaml slider_sim.disturbance_start_s'
    else:
        start, source = DEFAULT_DISTURBANCE_S, 'default (paper, no params.yaml value)'
    return RunData(run_dir, trials, bad, params, summary, start, source, warnings)


# -- figures ------------------------------------------------------------------------------

@dataclass(frozen=True)
class ComparisonRow:
    """One line of the paper-vs-measured table."""

    figure: str
    paper: str
    measured: str
    trial: str
    result: str  # 'PASS', 'FAIL' or 'n/a'


def _sci(x: float) -> str:
    """7e-03 -> 7e-3."""
    mant, _, exp = f'{x:.0e}'.partition('e')
    return f'{mant}e{int(exp)}'


def _fmt(x: float | None) -> str:
    return '—' if x is None or not math.isfinite(x) else f'{x:.3e}'


def paper_comparison(run: RunData) -> list[ComparisonRow]:
    """Paper figures beside the measured ones (pass = measured below the paper's bound)."""
    rows = []

    def peak(figure: str, trial: TrialResult | None, bound: float, what: str) -> None:
        if trial is None:
            rows.append(ComparisonRow(figure, f'< {_sci(bound)} m', f'no {what} trial', '—', 'n/a'))
        else:
            rows.append(ComparisonRow(figure, f'< {_sci(bound)} m',
                                      f'{_fmt(trial.max_abs_error_m)} m',
                                      f'k = {trial.k}',
                                      'PASS' if trial.max_abs_error_m < bound else 'FAIL'))

    pd, lffc, ilc = run.of_phase('pd'), run.of_phase('lffc'), run.of_phase('ilc')
    peak('PD-only peak max|e| (Fig. 6)', pd[0] if pd else None, PAPER['pd_peak_m'], 'PD-only')
    peak('LFFC + PD peak max|e| (Fig. 7)', lffc[0] if lffc else None, PAPER['lffc_peak_m'],
         'LFFC')
    peak('ILC last-iteration peak max|e| (Fig. 9)', ilc[-1] if ilc else None,
         PAPER['ilc_peak_m'], 'ILC')
    bound = PAPER['ilc_peak_m']
    first = next((i for i, t in enumerate(ilc) if t.max_abs_error_m < bound), None)
    if not ilc:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {_sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', 'no ILC trial', '—', 'n/a'))
    elif first is None:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {_sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', f'not reached in {len(ilc)} iterations',
                                  f'k = {ilc[0].k}..{ilc[-1].k}', 'FAIL'))
    else:
        rows.append(ComparisonRow(f'ILC iterations to max|e| < {_sci(bound)} m (Figs. 8-9)',
                                  'not stated (reached)', f'{first + 1} ILC iterations',
                                  f'k = {ilc[first].k}', 'PASS'))
    return rows


def _plt() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    plt.rcParams.update({'figure.dpi': 110, 'axes.grid': True, 'grid.alpha': 0.35,
                         'font.size': 9, 'legend.fontsize': 8})
    return plt


def _disturbance_line(ax: Any, run: RunData, t: np.ndarray) -> None:
    """Dashed line at the disturbance start, if it falls inside the trial."""
    ts = run.disturbance_start_s
    if t.size and t[0] <= ts <= t[-1]:
        ax.axvline(ts, color='tab:purple', ls='--', lw=1.0,
                   label=f'disturbance start t = {ts:g} s')


def _bound_lines(ax: Any, bound: float | None, e: np.ndarray) -> None:
    """±bound [m] lines (none for ``None``: a run that is not the paper's); when the
    error is far below the bound (< 20 %) they would flatten it, so the bound is only
    named in the legend (off scale).
    """
    if bound is None:
        return
    peak = float(np.max(np.abs(e))) if e.size else 0.0
    if peak >= 0.2 * bound:
        ax.axhline(bound, color='gray', ls=':', lw=1.0, label=f'paper bound ±{_sci(bound)} m')
        ax.axhline(-bound, color='gray', ls=':', lw=1.0)
    else:
        ax.plot([], [], ' ', label=f'paper bound ±{_sci(bound)} m (off scale)')


#: Line styles of joints 0, 1, 2, 3 (one joint: the first, as before several joints).
_JOINT_STYLES = ('-', '-.', ':', (0, (5, 1)))


def _joint_color(base: str, j: int) -> str:
    """``base`` for joint 0, then other tab colours for the next joints."""
    others = ('tab:orange', 'tab:green', 'tab:brown', 'tab:pink')
    return base if j == 0 else others[(j - 1) % len(others)]


def _tracking_figure(plt: Any, run: RunData, trial: TrialResult, title: str,
                     bound: float | None, out: Path) -> None:
    """r, y vs t; e vs t with the paper's bound; currents if the trial data has them."""
    sig = {name: np.atleast_2d(v) for name, v in (trial.signals or {}).items()}
    currents = [s for s in ('u_fb', 'u_lffc', 'u_ff') if s in sig
                and sig[s].shape == trial.e.shape and np.any(sig[s])]
    if [c for c in currents if c != 'u_fb'] and 'u' in sig and sig['u'].shape == trial.e.shape:
        currents.append('u')
    rows = 3 if currents else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.5 * rows + 0.6), sharex=True,
                             layout='constrained')
    ax = axes[0]
    for j, (tag, row) in enumerate(trial.rows()):
        ax.plot(trial.t, trial.r[row], color='k', lw=1.6, ls=_JOINT_STYLES[j % 4],
                label=f'reference r{tag}')
        ax.plot(trial.t, trial.y[row], color=_joint_color('tab:blue', j), lw=1.0, ls='--',
                label=f'output y{tag}')
    ax.set_ylabel('position [m]')
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    fig.suptitle(f'{title} — trial k = {trial.k} ({run.name})')
    ax = axes[1]
    for j, (tag, row) in enumerate(trial.rows()):
        ax.plot(trial.t, trial.e[row], color=_joint_color('tab:red', j), lw=0.9,
                label=f'error e = r − y{tag}')
    _bound_lines(ax, bound, trial.e)
    _disturbance_line(ax, run, trial.t)
    ax.set_ylabel('tracking error [m]')
    ax.ticklabel_format(axis='y', style='sci', scilimits=(-2, 2))
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    if currents:
        ax = axes[2]
        labels = {'u_fb': 'PD output u_fb', 'u_lffc': 'LFFC feed-forward u_lffc',
                  'u_ff': 'ILC feed-forward Δu', 'u': 'total command u'}
        for tag, row in trial.rows():
            for s in currents:
                ax.plot(trial.t, sig[s][row], lw=0.9, label=labels[s] + tag)
        ax.set_ylabel('motor current [A]')
        ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    axes[-1].set_xlabel('time t [s]')
    fig.savefig(out)
    plt.close(fig)


def _ideal_lffc(run: RunData, joint: str = '') -> dict[str, Any]:
    """Ideal a_m = m/km, b_m = d/km, c_m = dc/km and d_m = −F_dist/km (a step at the
    disturbance start), from params.yaml slider_sim (``joint``'s ``<joint>.<name>``
    where set; empty if absent).
    """
    def value(name: str) -> Any:
        own = _node_param(run.params, 'slider_sim', f'{joint}.{name}') if joint else None
        return own if own is not None else _node_param(run.params, 'slider_sim', name)
    p = {name: value(name) for name in
         ('mass_kg', 'motor_constant_n_per_a', 'viscous_friction_ns_per_m',
          'coulomb_friction_n', 'disturbance_force_n')}
    km = p['motor_constant_n_per_a']
    if not isinstance(km, (int, float)) or km <= 0:
        return {}
    out: dict[str, Any] = {}
    for name, key in (('a_m', 'mass_kg'), ('b_m', 'viscous_friction_ns_per_m'),
                      ('c_m', 'coulomb_friction_n')):
        if isinstance(p[key], (int, float)):
            out[name] = float(p[key]) / km
    force = p['disturbance_force_n']
    out['d_m'] = ('step', 0.0, -float(force) / km if isinstance(force, (int, float)) else 0.0)
    return out


def _lffc_parameter_figure(plt: Any, run: RunData, trial: TrialResult, out: Path) -> None:
    lp = trial.lffc
    assert lp is not None
    ideal = _ideal_lffc(run, trial.joint_names[0] if trial.joint_names else '')
    n = len(lp.names)
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 1.9 * n + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    t_end = float(trial.t[-1]) if trial.t.size else float(lp.t[-1])
    for i, (ax, name) in enumerate(zip(axes, lp.names)):
        style = '-' if lp.t.size > 20 else 'o-'
        ax.plot(lp.t, lp.values[:, i], style, color='tab:orange', lw=1.2, ms=3,
                label=f'learned {name}')
        target = ideal.get(name)
        if isinstance(target, tuple):
            _, before, after = target
            ts = run.disturbance_start_s
            ax.step([0.0, ts, t_end], [before, after, after], where='post', color='k',
                    ls='--', lw=1.0, label=f'ideal −F_dist/km ({after:.4g} from {ts:g} s)')
        elif target is not None:
            ax.axhline(target, color='k', ls='--', lw=1.0, label=f'ideal {target:.4g}')
        ax.set_ylabel(f'{name} [{PARAM_UNITS.get(name, "?")}]')
        ax.legend(loc='best', framealpha=0.85)
    of_joint = f' of joint {trial.joint_names[0]}' if len(trial.joint_names) > 1 else ''
    axes[0].set_title(f'LFFC parameters{of_joint} during trial k = {trial.k}'
                      + ('' if ideal else ' (no params.yaml: ideal values unknown)'))
    axes[-1].set_xlabel('trial time t [s] (receive time mapped onto state stamps)')
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def _ilc_figure(plt: Any, run: RunData, last: TrialResult, out: Path) -> None:
    """Fig. 8: last iteration's y over r; ε = Σ|r − y| per iteration."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.0, 3.8))
    for j, (tag, row) in enumerate(last.rows()):
        ax1.plot(last.t, last.r[row], color='k', lw=1.8, ls=_JOINT_STYLES[j % 4],
                 label=f'reference r{tag}')
        ax1.plot(last.t, last.y[row], color=_joint_color('tab:cyan', j), lw=0.9, ls='--',
                 label=f'output y{tag} (k = {last.k})')
    ax1.set_xlabel('time t [s]')
    ax1.set_ylabel('position [m]')
    ax1.set_title('last ILC iteration: output over reference')
    ax1.legend(loc='center right', framealpha=0.85)
    for phase in PHASE_COLORS:
        ts = run.of_phase(phase)
        if ts:
            ax2.plot([t.k for t in ts], [t.sum_abs_error_m for t in ts],
                     PHASE_MARKERS.get(phase, 'o'),
                     color=PHASE_COLORS[phase], ms=4, label=phase.upper(), zorder=3)
    ax2.plot([t.k for t in run.trials], [t.sum_abs_error_m for t in run.trials], '-',
             color='gray', lw=0.8, zorder=2)
    ax2.set_xlabel('iteration (trial k)')
    ax2.set_ylabel('ε = Σₙ |rₙ − yₙ|  [m]')
    ax2.set_title('error norm per iteration (paper eq. 7)')
    ax2.set_ylim(bottom=0.0)
    ax2.legend(loc='upper right')
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def _last_error_figure(plt: Any, run: RunData, last: TrialResult, out: Path) -> None:
    fig, ax = plt.subplots(figsize=(8.0, 3.6), layout='constrained')
    for j, (tag, row) in enumerate(last.rows()):
        ax.plot(last.t, last.e[row], color=_joint_color('tab:blue', j), lw=0.9,
                label=f'error e = r − y{tag} (k = {last.k})')
    _bound_lines(ax, PAPER['ilc_peak_m'] if run.is_paper else None, last.e)
    _disturbance_line(ax, run, last.t)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('tracking error [m]')
    ax.ticklabel_format(axis='y', style='sci', scilimits=(-2, 2))
    fig.suptitle(f'last ILC iteration k = {last.k}: max|e| = {last.max_abs_error_m:.2e} m')
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
              borderaxespad=0.2)
    fig.savefig(out)
    plt.close(fig)


def _learning_curve(plt: Any, run: RunData, out: Path) -> None:
    """max|e| and RMS e per iteration on a log scale, markers coloured by phase."""
    fig, ax = plt.subplots(figsize=(9.0, 3.8))
    ks = [t.k for t in run.trials]
    ax.semilogy(ks, [t.max_abs_error_m for t in run.trials], '-', color='tab:blue', lw=1.2,
                label='max|e|')
    ax.semilogy(ks, [t.rms_error_m for t in run.trials], '--', color='tab:green', lw=1.2,
                label='RMS e')
    names = run.trials[0].joint_names if run.trials else ()
    if len(names) > 1 and all(len(t.joint_max_abs_error_m) == len(names) for t in run.trials):
        for j, name in enumerate(names):
            ax.semilogy(ks, [t.joint_max_abs_error_m[j] for t in run.trials],
                        _JOINT_STYLES[(j + 1) % 4], color=_joint_color('tab:purple', j), lw=1.0,
                        label=f'max|e| {name}')
    for phase in PHASE_COLORS:
        ts = run.of_phase(phase)
        marker = PHASE_MARKERS.get(phase, 'o')
        if ts:
            ax.semilogy([t.k for t in ts], [t.max_abs_error_m for t in ts], marker, ms=5,
                        color=PHASE_COLORS[phase], label=f'{phase.upper()} trial', zorder=3)
            ax.semilogy([t.k for t in ts], [t.rms_error_m for t in ts], marker, ms=5,
                        color=PHASE_COLORS[phase], zorder=3)
    for name, key, color in (('PD', 'pd_peak_m', 'tab:red'), ('LFFC', 'lffc_peak_m', 'tab:orange'),
                             ('ILC', 'ilc_peak_m', 'tab:blue')) if run.is_paper else ():
        ax.axhline(PAPER[key], color=color, ls=':', lw=1.0,
                   label=f'paper {name} bound {_sci(PAPER[key])} m')
    ax.set_xlabel('iteration (trial k)')
    ax.set_ylabel('tracking error [m] (log scale)')
    ax.set_title(f'learning curve — {run.name}')
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


# -- markdown -----------------------------------------------------------------------------

def _start_note(run: RunData, trial: TrialResult) -> str:
    """A sentence on the unlearnable start error of ``trial`` when the reference does
    not start at the plant's initial state (summary.json ``reference_start``) or the
    largest error is at the start; '' otherwise.
    """
    from ilc_controller.metrics import start_split
    if trial.t.size < 2:
        return ''
    s = start_split(np.zeros_like(trial.e), -trial.e, float(trial.t[1] - trial.t[0]))
    start = run.summary.get('reference_start') if isinstance(run.summary, dict) else None
    away = isinstance(start, dict) and start.get('at_rest') is False
    if not (away or s.max_abs_error_start_m > s.max_abs_error_rest_m):
        return ''
    why = ("the reference does not start at the plant's initial state ("
           + '; '.join(start.get('problems', [])) + ')' if away
           else 'the largest error is at the start of the trial')
    return (f' Start of the trial: {why}; max|e| over the first {s.window_s:g} s = '
            f'{_fmt(s.max_abs_error_start_m)} m, which learning cannot remove (the plant '
            f'starts every trial at rest), and {_fmt(s.max_abs_error_rest_m)} m over the rest.')


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    out += ['| ' + ' | '.join(str(c).replace('|', '\\|') for c in row) + ' |' for row in rows]
    return out


def _count(got: int, expected: int) -> str:
    return str(got) if got == expected else f'{got} ⚠'


def build_report(run_dir: Path | str, out_dir: Path | str | None = None,
                 log: Any = None, workers: int = 1) -> Path:
    """Write ``report.md`` and the PNG figures; returns the report path (``workers``:
    processes that read the bags and draw the one-trial figures, as :func:`load_run`
    says; the same report).

    Raises:
        ReportError: no folder, no bags, or none readable.
    """
    with _Workers(workers) as pool:
        return _build_report(run_dir, out_dir, log, pool)


def _build_report(run_dir: Path | str, out_dir: Path | str | None, log: Any,
                  pool: _Workers) -> Path:
    run = _load_run(run_dir, log, pool)
    out = Path(out_dir) if out_dir is not None else run.run_dir / 'report'
    out.mkdir(parents=True, exist_ok=True)
    md: list[str] = [f'# ilc-motion report: {run.name}', '',
                     f'Run folder: `{run.run_dir}`. Computed from the trial bags only '
                     f'(e = r − y, state stamps matched to reference samples); '
                     f'{len(run.trials)} readable trial bag(s)'
                     + (f', **{len(run.bad)} unreadable**' if run.bad else '') + '.', '']
    if run.bad:
        md += ['## Unreadable bags', '',
               'These bags were skipped; the report is built from the others.', '']
        md += [f'- `{b.path.name}`: {b.reason}' for b in run.bad] + ['']
    pd, lffc, ilc = run.of_phase('pd'), run.of_phase('lffc'), run.of_phase('ilc')
    first_n = run.trials[0].t.size
    dt = float(run.trials[0].t[1] - run.trials[0].t[0]) if first_n > 1 else float('nan')
    md += [f'N = {first_n} samples, dt = {dt * 1e3:.3g} ms; trials: '
           f'{len(pd)} PD-only, {len(lffc)} LFFC + PD, {len(ilc)} ILC'
           + (f', {len(exc)} excitation (model-free law: not counted as ILC iterations)'
              if (exc := run.of_phase('excitation')) else '') + '. '
           f'Disturbance start t = {run.disturbance_start_s:g} s ({run.disturbance_source})'
           + ('' if first_n and run.trials[0].t[0] <= run.disturbance_start_s
              <= run.trials[0].t[-1] else ', outside the trial: not marked') + '.', '']

    judged = run.is_paper
    if judged:
        md += ['## Paper vs measured', '']
        md += _table(['figure', 'paper', 'measured', 'trial', 'result'],
                     [(r.figure, r.paper, r.measured, r.trial, f'**{r.result}**')
                      for r in paper_comparison(run)]) + ['']
    else:
        diffs = run.paper_differences
        md += ['## Measured figures', '',
               "This run is not the paper's experiment ("
               + ('differences: ' + '; '.join(f'`{d}`' for d in diffs[:12])
                  + (f'; and {len(diffs) - 12} more' if len(diffs) > 12 else '')
                  if diffs else 'no params.yaml record that it is')
               + "), so its figures are shown without judging them against the paper's.", '']
        md += _table(['figure', 'measured', 'trial'],
                     [(r.figure.replace('peak max', 'max'), r.measured, r.trial)
                      for r in paper_comparison(run)
                      if not r.figure.startswith('ILC iterations to')]) + ['']

    def paper(text: str) -> str:
        return f' (paper: {text})' if judged else ''

    figures: list[str] = []
    md += ['## Fig. 6 counterpart: PD only', '']
    if pd:
        pool.draw(_tracking_figure, _with_trial(run, pd[0]), pd[0], 'PD only (paper Fig. 6)',
                  PAPER['pd_peak_m'] if judged else None, out / 'fig6_pd_only.png')
        figures.append('fig6_pd_only.png')
        md += [f'Trial k = {pd[0].k}: max|e| = {_fmt(pd[0].max_abs_error_m)} m'
               f'{paper("< 7e-3 m")}.', '', '![PD only](fig6_pd_only.png)', '']
    else:
        md += ['No PD-only trial (all-zero feed-forward) among the readable bags.', '']

    md += ['## Fig. 7 counterpart: LFFC + PD', '']
    if lffc:
        t = lffc[0]
        pool.draw(_tracking_figure, _with_trial(run, t), t, 'LFFC + PD (paper Fig. 7)',
                  PAPER['lffc_peak_m'] if judged else None, out / 'fig7_lffc_pd.png')
        figures.append('fig7_lffc_pd.png')
        md += [f'Trial k = {t.k}: max|e| = {_fmt(t.max_abs_error_m)} m{paper("< 3e-3 m")}.', '',
               '![LFFC + PD](fig7_lffc_pd.png)', '']
        if t.lffc is not None:
            pool.draw(_lffc_parameter_figure, _with_trial(run, t), t,
                      out / 'fig7b_lffc_parameters.png')
            figures.append('fig7b_lffc_parameters.png')
            last_vals = ', '.join(f'{n} = {v:.4g} {PARAM_UNITS.get(n, "")}'
                                  for n, v in zip(t.lffc.names, t.lffc.values[-1]))
            ideal = _ideal_lffc(run, t.joint_names[0] if t.joint_names else '')
            ideal_txt = ', '.join(f'{n} = {v:.4g}' for n, v in ideal.items()
                                  if not isinstance(v, tuple))
            of_joint = (f' of the first joint, {t.joint_names[0]}'
                        if len(t.joint_names) > 1 else '')
            md += [f'Learned parameters{of_joint} ({t.lffc.values.shape[0]} messages), last: '
                   f'{last_vals}.'
                   + (f' Ideal (params.yaml): {ideal_txt}.' if ideal_txt else ''), '',
                   '![LFFC parameters](fig7b_lffc_parameters.png)', '']
        else:
            md += ['The bag holds no `lffc/parameters` messages.', '']
    else:
        md += ['No LFFC trial in this run (no bag with `lffc/parameters`).', '']

    md += ['## Fig. 8 / 9 counterparts: ILC', '']
    if ilc:
        last = ilc[-1]
        pool.draw(_last_error_figure, _with_trial(run, last), last,
                  out / 'fig9_last_iteration_error.png')
        _ilc_figure(_plt(), run, last, out / 'fig8_ilc.png')  # every trial's ε: here
        figures += ['fig8_ilc.png', 'fig9_last_iteration_error.png']
        after = last.t >= run.disturbance_start_s
        before = ~after
        split = ''
        if np.any(after) and np.any(before):
            peak_before = float(np.max(np.abs(last.e[:, before])))
            split = (f' Before the disturbance max|e| = {_fmt(peak_before)}'
                     f' m, from t = {run.disturbance_start_s:g} s on '
                     f'{_fmt(float(np.max(np.abs(last.e[:, after]))))} m.')
        if len(last.joint_max_abs_error_m) > 1:
            split += ' Per joint: ' + ', '.join(
                f'{name} {_fmt(v)} m' for name, v in zip(last.joint_names,
                                                        last.joint_max_abs_error_m)) + '.'
        md += [f'Last ILC iteration k = {last.k}: max|e| = {_fmt(last.max_abs_error_m)} m, '
               f'ε = {last.sum_abs_error_m:.4g} m{paper("< 2e-4 m")}.' + split
               + _start_note(run, last), '',
               '![ILC](fig8_ilc.png)', '', '![last iteration error](fig9_last_iteration_error.png)',
               '']
    else:
        md += ['No ILC trial among the readable bags.', '']

    _learning_curve(_plt(), run, out / 'learning_curve.png')
    pool.wait()
    figures.append('learning_curve.png')
    md += ['## Learning curve', '', '![learning curve](learning_curve.png)', '']

    md += ['## Trials', '']
    names = run.trials[0].joint_names if run.trials else ()
    several = len(names) > 1 and all(t.joint_names == names for t in run.trials)
    joint_cols = [f'max\\|e\\| {name} [m]' for name in names] if several else []
    md += _table(['k', 'phase', 'max\\|e\\| [m]', *joint_cols, 'RMS e [m]', 'ε = Σ\\|e\\| [m]',
                  'states', 'commands', 'bag', 'e from'],
                 [(str(t.k), t.phase, f'{t.max_abs_error_m:.6e}',
                   *([f'{v:.6e}' for v in t.joint_max_abs_error_m] if several else []),
                   f'{t.rms_error_m:.6e}',
                   f'{t.sum_abs_error_m:.6e}', _count(t.states, t.t.size + 1),
                   _count(t.commands, t.t.size), f'`{t.bag.name}`', t.source)
                  for t in run.trials]) + ['']
    if several:
        md += ["max|e| is the largest over the joints; RMS and ε are over every joint's "
               'samples.', '']
    md += ['States / commands: messages in the bag (expected N + 1 / N; ⚠ = fewer or '
           'more). "e from": the bag\'s states matched to the reference, or the trial data '
           'when the bag lost states.', '']
    md += _timing_section(run)
    notes = [f'- k = {t.k}: {n}' for t in run.trials for n in t.notes] + \
            [f'- {w}' for w in run.warnings]
    if notes:
        md += ['## Notes', ''] + notes + ['']
    md += ['Figures: ' + ', '.join(f'`{f}`' for f in figures) + '.', '']
    report = out / 'report.md'
    report.write_text('\n'.join(md))
    return report


def _timing_section(run: RunData) -> list[str]:
    """The wall-clock plant's command timing per trial (nothing for a lockstep run)."""
    timed = [t for t in run.trials if t.timing is not None]
    if not timed:
        return []
    md = ['## Command timing (wall-clock plant)', '',
          "Per trial, from the bag's `slider/command_timing`: commands on time / late / "
          'missing of N and the state-to-command latency. The learner refuses a trial '
          'above its `max_command_miss_fraction`; the orchestrator runs it again (its bag '
          'is set aside as `trial_<k>_aborted`).', '']
    md += _table(['k', 'on time', 'late', 'missing', 'miss [%]', 'p50 [ms]', 'p99 [ms]',
                  'max [ms]'],
                 [(str(t.k), str(t.timing.commands_on_time), str(t.timing.commands_late),
                   str(t.timing.commands_missing), f'{100 * t.timing.miss_fraction:.2f}',
                   f'{t.timing.latency_p50_s * 1e3:.3f}', f'{t.timing.latency_p99_s * 1e3:.3f}',
                   f'{t.timing.latency_max_s * 1e3:.3f}') for t in timed]) + ['']
    return md


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``build_report.py RUN_DIR [--out DIR] [--workers N]``; exit 1 with a clear
    message on errors.
    """
    import argparse
    parser = argparse.ArgumentParser(description='Markdown + PNG report of an ilc-motion run '
                                     'folder, computed from its trial bags.')
    parser.add_argument('run_dir', type=Path, help='run folder (runs/<stamp>_<name>/)')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default RUN_DIR/report)')
    parser.add_argument('--workers', type=int, default=available_cpus(),
                        help='processes that read the bags and draw the one-trial figures '
                        '(default: the CPUs this process may use, %(default)s here; 1 = this '
                        f'process only; bags under {PARALLEL_MIN_BYTES >> 20} MB in all: '
                        'this process)')
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')

    def log(msg: str) -> None:
        print(f'warning: {msg}', file=sys.stderr)

    try:
        report = build_report(args.run_dir, args.out, log=log, workers=args.workers)
    except ReportError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'error: cannot write the report: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted: the report is not complete', file=sys.stderr)
        return 130
    print(f'report: {report}')
    return 0
