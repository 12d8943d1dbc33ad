"""Reading a run folder for the report: every trial bag (:func:`analyse_bag`, e = r − y
from the standard messages, state stamps matched to reference samples,
:func:`ilc_motion.bags.error_from_bag`) and the optional params.yaml and summary.json.

Phase of a trial: the ``phase`` of its bag's ``ilc/trial_data`` (the experiment
plan's, sent in ``trial/start`` and echoed by the controller); a bag without trial
data takes the ``phase`` of its summary.json row, else ``lffc`` if it has
``lffc/parameters``, else ``pd`` for trial 0 and ``ilc`` after (noted as a guess).

Added here because :mod:`ilc_motion.bags` lacks it: :func:`read_lffc_parameters`.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ilc_motion_common.array_codec import PHASE_NAMES, lffc_parameter_values

from . import bags
from .bag_store import BagSource, messages_of
from .report_data import (DEFAULT_DISTURBANCE_S, LFFC_PARAMETERS, BadBag, LffcParameters,
                          ReportError, RunData, TrialResult, node_param, short_error)
from .report_workers import Workers

__all__ = ['read_lffc_parameters', 'analyse_bag', 'load_run', 'load_run_with']

#: What the report reads of a bag (slider/command only by its count in the index).
_REPORT_TOPICS = (bags.TRIAL_START, bags.REFERENCE, bags.SLIDER_STATE, bags.TRIAL_DATA,
                  bags.FEEDFORWARD, LFFC_PARAMETERS, bags.COMMAND_TIMING)


def read_lffc_parameters(path: BagSource, state_receive_ns: np.ndarray | None = None,
                         state_t: np.ndarray | None = None) -> LffcParameters | None:
    """The ``lffc/parameters`` messages of a bag, or None if it has none.

    Each message's receive time is mapped onto trial time by interpolating the
    states' (receive time, stamp) pairs when given, else it is the time since the
    first message [s].
    """
    recv: list[int] = []
    rows: list[np.ndarray] = []
    names: tuple[str, ...] = ('a_m', 'b_m', 'c_m', 'd_m')
    for ts, msg in messages_of(path, LFFC_PARAMETERS):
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
    trial = bags.read_trial(bag) if counts.get(bags.TRIAL_DATA, 0) else None
    signals = trial.signals if trial is not None else None
    err, source = _error(bag, path, signals, notes)
    k = _trial_index(bag, path, counts, trial.trial if trial is not None else None)
    lffc = None
    if counts.get(LFFC_PARAMETERS, 0):
        states = bags.read_states(bag)
        lffc = read_lffc_parameters(bag, states.receive_ns, states.t)
    phase = _phase(k, PHASE_NAMES[trial.phase] if trial is not None else None,
                   phase_override, lffc is not None, notes)
    timing = bags.read_command_timing(bag).get(int(k)) \
        if counts.get(bags.COMMAND_TIMING, 0) else None
    from ilc_controller.metrics import joint_metrics, trial_metrics
    figures = trial_metrics(err.r, err.y)
    names = tuple(trial.joint_names) if trial is not None \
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


def _error(bag: Any, path: Path, signals: dict[str, np.ndarray] | None,
           notes: list[str]) -> tuple[bags.ErrorData, str]:
    """The trial's e = r − y [m] and where it came from: the bag's states matched to the
    reference ('states'), else the controller's trial data when the recorder lost states
    ('trial data'); a difference between the two is noted.
    """
    try:
        err = bags.error_from_bag(bag)
    except bags.BagError as exc:
        if signals is None or 'r' not in signals or 'y' not in signals:
            raise
        # the recorder lost states, but the controller's trial data is complete
        r, y = np.atleast_2d(signals['r']), np.atleast_2d(signals['y'])
        n = np.arange(r.shape[-1])
        t = signals['t'] if 't' in signals else n * bags.read_reference(bag).dt
        notes.append(f'{str(exc).replace(f"{path}: ", "")}: error taken from ilc/trial_data')
        return bags.ErrorData(n, t, r, y, r - y), 'trial data'
    if signals is not None and signals.get('e') is not None \
            and np.shape(signals['e'])[-1] == err.e.shape[-1]:
        diff = float(np.max(np.abs(signals['e'] - err.e)))
        if diff > 1e-9:
            notes.append(f'trial data e differs from the bag states by {diff:.2e} m')
    return err, 'states'


def _trial_index(bag: Any, path: Path, counts: dict[str, int], k: int | None) -> int:
    """The trial's k: its trial data's, else the last ``trial/start``, else the bag name's."""
    if k is None and counts.get(bags.TRIAL_START, 0):
        starts = bags.read_trial_start(bag)
        k = starts[-1] if starts else None
    if k is None:
        k = _bag_index(path)
    if k is None:
        raise ReportError('cannot tell the trial index (no trial data, trial/start or '
                          'trial_NNNN name)')
    return k


def _phase(k: int, data_phase: str | None, phase_override: dict[int, str] | None,
           has_lffc: bool, notes: list[str]) -> str:
    """The phase: the trial data's (the experiment plan's, echoed by the controller);
    without trial data the summary row's, else a guess from k (noted).
    """
    if data_phase is not None:
        return data_phase
    if phase_override and k in phase_override:
        return phase_override[k]
    if has_lffc:
        return 'lffc'
    notes.append('no trial data in the bag: phase guessed from k')
    return 'pd' if k == 0 else 'ilc'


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
        warnings.append(f'{path.name} ignored ({short_error(exc)})')
        return None
    return doc if isinstance(doc, dict) else None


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
        return None, short_error(exc) + ' (truncated or corrupt bag?)'


def load_run(run_dir: Path | str, log: Any = None, workers: int = 1) -> RunData:
    """Read every trial bag of a run folder; unreadable bags are collected, not fatal.

    ``workers`` > 1 reads the bags on that many processes (``multiprocessing`` spawn:
    a caller's script must guard its top level with ``if __name__ == '__main__':``, as
    build_report.py and run_experiment.py do) when they hold at least
    :data:`PARALLEL_MIN_BYTES`; the result is the same.

    Raises:
        ReportError: no folder, no bags, or no readable bag.
    """
    with Workers(workers) as pool:
        return load_run_with(run_dir, log, pool)


def load_run_with(run_dir: Path | str, log: Any, pool: Workers) -> RunData:
    """:func:`load_run` on the given workers (which the caller goes on using)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportError(f'run folder {run_dir} does not exist')
    paths = _find_bags(run_dir)
    if not paths:
        raise ReportError(f'no trial bags in {run_dir} (expected {run_dir}/bags/trial_NNNN/)')
    warnings: list[str] = []
    from .experiment import PARAMS_FILE
    params = _load_optional(run_dir / PARAMS_FILE, warnings)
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
    dist = node_param(params, 'slider_sim', 'disturbance_start_s')
    if isinstance(dist, (int, float)) and math.isfinite(dist):
        start, source = float(dist), 'params.yaml slider_sim.disturbance_start_s'
    else:
        start, source = DEFAULT_DISTURBANCE_S, 'default (paper, no params.yaml value)'
    return RunData(run_dir, trials, bad, params, summary, start, source, warnings)
