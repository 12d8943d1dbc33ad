"""jtc_learner's trial sequence without ROS (ilc_controller.jtc_session): the window of a
trial, what the recorder keeps or refuses, when a recording is over, and the run's count
of trials and refusals.
"""
from __future__ import annotations

import struct

import numpy as np
import pytest

from ilc_controller.jtc_session import (Learned, Progress, StateRecorder, learn_trial,
                                        trial_window)
from ilc_controller.metrics import TrialMetrics
from ilc_controller.resample import ResampleError, ResampleReport, ResampleSettings

MS = 1_000_000


def state_bytes(stamp_ns: int, frame: bytes = b'') -> bytes:
    """The head of a JointState's CDR bytes: encapsulation, stamp, then anything."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nsec) + frame + b'\x00' * 8


def test_trial_window_starts_after_the_delay_and_the_previous_release() -> None:
    w = trial_window(now_ns=10_000 * MS, earliest_ns=0, n=500, dt_ns=MS,
                     last_point_ns=699 * MS, start_delay_s=0.3, margin_s=0.05, settle_s=0.1)
    assert w.start_ns == 10_300 * MS
    assert (w.record_from_ns, w.record_to_ns) == (10_290 * MS, 10_849 * MS)
    assert (w.send_after_ns, w.next_start_ns) == (10_999 * MS, 11_099 * MS)
    # sent early (before the previous release + settle): it starts at that time
    later = trial_window(10_500 * MS, w.next_start_ns, 500, MS, 699 * MS, 0.3, 0.05, 0.1)
    assert later.start_ns == w.next_start_ns


def test_recorder_keeps_the_window_refuses_untagged_and_ends() -> None:
    w = trial_window(0, 0, 100, MS, 99 * MS, 0.0, 0.0, 0.0)
    rec = StateRecorder(check=lambda data: b'TAG' in data)
    assert rec.offer(state_bytes(5 * MS))          # not recording: ignored
    rec.begin(w)
    assert rec.recording
    assert rec.offer(state_bytes(-11 * MS, b'TAG'))   # before the window: not kept
    assert rec.offer(state_bytes(3 * MS, b'TAG'))
    assert not rec.offer(state_bytes(4 * MS))         # untagged: refused
    assert [t for t, _ in rec.samples] == [3 * MS] and rec.refused == 1
    assert 'refused as not tagged' in rec.refused_text()
    assert not rec.due(now_ns=99 * MS, wait_s=1.0)
    assert rec.due(now_ns=99 * MS + 1_000 * MS + 1, wait_s=1.0)   # wait_s past the end
    assert not rec.recording
    rec.begin(w)
    assert rec.samples == [] and rec.refused == 0 and rec.refused_text() == ''
    rec.offer(state_bytes(100 * MS, b'TAG'))          # stamped past the window: complete
    assert rec.due(now_ns=0, wait_s=60.0)


def test_learn_trial_without_samples_says_why() -> None:
    rec = StateRecorder(check=lambda data: False)
    rec.begin(trial_window(0, 0, 10, MS, 9 * MS, 0.0, 0.0, 0.0))
    rec.offer(state_bytes(MS))
    with pytest.raises(ResampleError, match='0 joint_states samples.*1 refused as not tagged'):
        learn_trial(None, ['slider'], np.zeros((1, 10)), np.zeros((1, 10)), 1e-3, rec, 0,
                    lambda d: d, np.zeros((1, 10)), ResampleSettings())


def test_progress_counts_trials_and_refusals() -> None:
    out = Learned(np.zeros((1, 3)), TrialMetrics(2e-3, 1e-3, 0.1), [TrialMetrics(2e-3, 1e-3, 0.1)],
                  ResampleReport())
    run = Progress(iterations=1, max_refusals=2)
    assert not run.refused(0, 'gap')
    assert run.status_fields(['slider'])['reason'] == 'gap'
    assert not run.learned(0, out) and (run.k, run.refusals, run.reason) == (1, 0, '')
    assert not run.refused(1, 'gap') and run.refused(1, 'gap')   # 2 in a row: give up
    assert run.learned(1, out)                                    # trial `iterations`: done
    fields = run.status_fields(['slider'])
    assert fields['last_trial'] == 1 and fields['last_max_abs_error_m'] == 2e-3
    assert np.isnan(Progress(1, 1).status_fields(['a', 'b'])['last_max_abs_error_per_joint_m']
                    ).all()
