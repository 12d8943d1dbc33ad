"""The run folder ``runs/<YYYYmmdd-HHMMSS>_<name>/``: ``params.yaml`` (the experiment,
every node's effective parameters, host, git state, versions, whether the run is the
paper's experiment: ``paper_setup``), ``processes.json`` (pids),
``summary.csv`` / ``summary.json`` (one row per trial, events, restarts, the time each
phase took: ``phase_timings_s``, :mod:`.phase_timings`) and the bags
set aside as ``bags/trial_<k>_aborted`` when a trial runs again.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import platform
import subprocess
from dataclasses import dataclass
from datetime import datetime
from importlib import metadata
from pathlib import Path
from typing import Any, Iterator

import yaml

from .paper_setup import paper_setup
from .experiment import PARAMS_FILE
from .repo import REPO_ROOT

DEFAULT_RUNS_DIR = REPO_ROOT / 'runs'


@dataclass
class TrialResult:
    """Figures of one trial: errors [m], wall time [s], recorded message counts
    (``states_distinct``: distinct state stamps in the bag, N + 1 when none was lost),
    and for a wall-clock trial the plant's command timing (counts, latencies [s]; None
    in lockstep).
    """

    k: int
    max_abs_error_m: float
    rms_error_m: float
    sum_abs_error_m: float
    trial_wall_s: float
    states_recorded: int | None
    commands_recorded: int | None
    bag_complete: bool | None = None
    states_distinct: int | None = None
    phase: str = ''             # 'pd' / 'lffc' / 'ilc': the trial data's (the plan's) phase
    commands_on_time: int | None = None
    commands_late: int | None = None
    commands_missing: int | None = None
    latency_p50_s: float | None = None
    latency_p99_s: float | None = None
    latency_max_s: float | None = None
    #: messages without the graph key's tag kept out of the trial's bag (another node's)
    messages_refused: int | None = None
    #: max|e| of each joint [m] (``max_abs_error_m`` is the largest of them)
    max_abs_error_per_joint_m: dict[str, float] = dataclasses.field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SUMMARY_FIELDS = [f.name for f in dataclasses.fields(TrialResult)]
_PER_JOINT = 'max_abs_error_per_joint_m'


def csv_row(row: dict[str, Any]) -> dict[str, Any]:
    """A summary.json trial row for summary.csv: the per-joint max|e| as columns
    ``max_abs_error_m[<joint>]``.
    """
    out = {k: v for k, v in row.items() if k != _PER_JOINT}
    out.update({f'max_abs_error_m[{joint}]': v for joint, v in row.get(_PER_JOINT, {}).items()})
    return out


def csv_fields(rows: list[dict[str, Any]]) -> list[str]:
    """summary.csv's columns: the TrialResult fields, the per-joint one as one column per
    joint of the rows.
    """
    joints = list(dict.fromkeys(j for row in rows for j in row.get(_PER_JOINT, {})))
    return [f for f in SUMMARY_FIELDS if f != _PER_JOINT] + \
        [f'max_abs_error_m[{joint}]' for joint in joints]


def versions() -> dict[str, str]:
    out = {'python': platform.python_version(), 'platform': platform.platform()}
    for dist in ('ros-jazzy-rclpy', 'rclpy', 'numpy', 'scipy', 'rosbags', 'mcap',
                 'mcap-ros2-support', 'rich', 'PyYAML'):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    out['rmw_implementation'] = os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')
    return out


def git_state() -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(['git', '-C', str(REPO_ROOT), *args], capture_output=True,
                              text=True, timeout=10).stdout.strip()
    try:
        return {'commit': git('rev-parse', 'HEAD') or None,
                'dirty': bool(git('status', '--porcelain'))}
    except (OSError, subprocess.SubprocessError):
        return {'commit': None, 'dirty': None}


@contextlib.contextmanager
def _replaced(path: Path, newline: str | None = None) -> Iterator[Any]:
    """Write ``path`` through ``<path>.tmp``, renamed over it once complete; on any
    error the temporary file is removed and ``path`` is left as it was.
    """
    tmp = path.with_name(path.name + '.tmp')
    try:
        with open(tmp, 'w', newline=newline) as handle:
            yield handle
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class RunFolder:
    """What a run writes to its folder ``run_dir`` (created by the caller): params.yaml,
    processes.json, summary.csv / summary.json, and the bags set aside
    (:attr:`aborted_bags`, paths relative to ``run_dir``).
    """

    def __init__(self, run_dir: Path, config: Any) -> None:
        self.run_dir = run_dir
        self.config = config
        self.aborted_bags: list[str] = []

    def write_params(self, effective_params: dict[str, dict[str, Any]],
                     domain_id: int | None) -> None:
        """``params.yaml``: the experiment, every node's effective parameters, host, git
        state, versions and whether it is the paper's set-up.
        """
        doc = {
            'experiment': dataclasses.asdict(self.config),
            'nodes': effective_params,
            'domain_id': domain_id,
            'run_dir': str(self.run_dir.resolve()),
            'started': datetime.now().isoformat(timespec='seconds'),
            'host': platform.node(),
            'cpus': os.cpu_count(),
            'git': git_state(),
            'versions': versions(),
            'paper_setup': paper_setup(self.config, effective_params),
        }
        with open(self.run_dir / PARAMS_FILE, 'w') as handle:
            yaml.safe_dump(doc, handle, sort_keys=False)

    def write_processes(self, processes: dict[str, Any], domain_id: int | None,
                        restarts: dict[str, int]) -> None:
        """``processes.json``: pids of the orchestrator and of the node processes."""
        doc = {'orchestrator': os.getpid(),
               'domain_id': domain_id,
               'nodes': {name: p.pid for name, p in processes.items()
                         if p.process is not None},
               'restarts': dict(restarts)}
        tmp = self.run_dir / 'processes.json.tmp'
        tmp.write_text(json.dumps(doc, indent=2))
        os.replace(tmp, self.run_dir / 'processes.json')

    def set_aside(self, bag: Path) -> Path | None:
        """Rename a closed bag of a trial that runs again to ``<bag>_aborted[_j]``."""
        if not bag.exists():
            return None
        target = bag.with_name(bag.name + '_aborted')
        j = 2
        while target.exists():
            target = bag.with_name(f'{bag.name}_aborted_{j}')
            j += 1
        os.replace(bag, target)
        self.aborted_bags.append(str(target.relative_to(self.run_dir)))
        return target

    def write_summary(self, results: list[TrialResult], n_samples: int | None,
                      dt_s: float | None, record: dict[str, Any]) -> None:
        """summary.csv (one row per trial of ``results``) and summary.json (the name, N,
        dt [s], the same rows, then ``record``: events, restarts, ...), each written
        whole or not at all (a full disk leaves the last complete one).
        """
        rows = [r.row() for r in results]
        with _replaced(self.run_dir / 'summary.csv', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=csv_fields(rows))
            writer.writeheader()
            writer.writerows(csv_row(row) for row in rows)
        doc = {'name': self.config.name, 'n_samples': n_samples, 'dt_s': dt_s,
               'trials': rows, **record}
        with _replaced(self.run_dir / 'summary.json') as handle:
            json.dump(doc, handle, indent=2)
