"""Disk space of a run (ilc_motion.disk_space) and what a full disk leaves
(run_guards.RunGuards.close_trial_bag with a recorder whose writes raise ENOSPC), and
the YAML values a user writes (ilc_motion.yaml_values), without ROS.
"""
from __future__ import annotations

import errno
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from ilc_motion import disk_space
from ilc_motion.disk_space import check_free_space, is_disk_full, run_bytes, trial_bytes
from ilc_motion.run_folder import RunFolder
from ilc_motion.run_guards import RunGuards
from ilc_motion.timing_probe import probe_lines
from ilc_motion.yaml_values import NonFiniteNumber, load_yaml
from ilc_motion_common.command_timing import CommandTiming


def test_a_trial_needs_at_least_what_the_paper_trials_wrote() -> None:
    # the paper's LFFC trial: bag 4.59 MB + learner record 1.12 MB for N = 10,000
    assert trial_bytes(10_000) >= 4_591_120 + 1_123_898
    assert trial_bytes(10_000, 2) > trial_bytes(10_000, 1)
    assert run_bytes(32, 10_000) == 32 * trial_bytes(10_000) + disk_space.REPORT_BYTES


def test_free_space_check_names_folder_and_sizes(tmp_path: Path, monkeypatch) -> None:
    run = tmp_path / 'not' / 'yet'
    monkeypatch.setattr(disk_space.shutil, 'disk_usage',
                        lambda p: SimpleNamespace(free=20_000_000))
    line = check_free_space(run, 41, 1000)
    assert line is not None and str(run) in line and '20.0 MB free' in line
    assert check_free_space(run, 5, 1000) is None


def test_disk_full_is_found_in_an_exception_chain() -> None:
    try:
        try:
            raise OSError(errno.ENOSPC, 'No space left on device')
        except OSError as exc:
            raise RuntimeError('writer failed') from exc
    except RuntimeError as outer:
        assert is_disk_full(outer)
    assert not is_disk_full(OSError(errno.EACCES, 'denied'))
    assert not is_disk_full(None)


class _FullDiskRecorder:
    """A recorder whose bag writes failed with ENOSPC and whose close raises it."""

    def __init__(self) -> None:
        self.write_failure = OSError(errno.ENOSPC, 'No space left on device')

    def close_bag(self) -> Any:
        raise OSError(errno.ENOSPC, 'No space left on device')


def test_a_bag_a_full_disk_cut_is_removed_and_the_error_raised(tmp_path: Path) -> None:
    guards = RunGuards(RunFolder(tmp_path, config=None), config=None, console=None)
    bag = tmp_path / 'bags' / 'trial_0002'
    bag.mkdir(parents=True)
    (bag / 'trial_0002.mcap').write_bytes(b'\x89MCAP0\r\n half')
    with pytest.raises(OSError) as raised:
        guards.close_trial_bag(_FullDiskRecorder(), bag, aborted=False)
    assert raised.value.errno == errno.ENOSPC
    assert not bag.exists()


def test_numbers_as_a_user_writes_them_and_no_nan() -> None:
    assert load_yaml('a: 1e-6\nb: 2E3\nc: .5\nd: -5e+3\ne: 3\nf: x') == {
        'a': 1e-6, 'b': 2000.0, 'c': 0.5, 'd': -5000.0, 'e': 3, 'f': 'x'}
    assert type(load_yaml('3')) is int and load_yaml("'1e-6'") == '1e-6'
    for text, column in (('k: .nan', 4), ('k: [1, inf]', 8), ('k: -.Inf', 4)):
        with pytest.raises(NonFiniteNumber, match=rf'F, line 1, column {column}: '):
            load_yaml(text, 'F')
    with pytest.raises(ValueError, match='F, line 2'):
        load_yaml('a: [1\nb: 2', 'F')


def test_the_probe_says_what_works_instead_when_the_rate_is_not_sustained() -> None:
    slow = CommandTiming(1000, 900, 100, 0, 1e-3, 4e-3, 9e-3)
    lines, ok = probe_lines(slow, 1e-3, 0.01, 4e-3)
    assert not ok and 'about 250 Hz' in lines[1]
    assert '--composed' in lines[2] and 'shared.dt_s' in lines[2] and 'JTC' in lines[2]
    fine = CommandTiming(1000, 995, 5, 0, 1e-4, 3e-4, 9e-4)
    lines, ok = probe_lines(fine, 1e-3, 0.01, 3e-4)
    assert ok and len(lines) == 2 and 'sustains dt = 1 ms' in lines[1]
    assert not math.isnan(fine.latency_p99_s)
