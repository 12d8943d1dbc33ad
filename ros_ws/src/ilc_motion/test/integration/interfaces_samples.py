"""Sample ilc_interfaces messages with known values, and a field-by-field comparison.

Shared by test_interfaces.py and its publisher process (interfaces_publisher.py).
Values are exact in binary (or NaN), so every transport and decoder must give
them back bit for bit.
"""
from __future__ import annotations

import array
import math
from typing import Any

import numpy as np

#: message type names, in the order they are published and written
NAMES = ('Signal', 'LockstepHealth', 'TrialData', 'Feedforward', 'LearnerStatus',
         'LffcParameters', 'TrialStart', 'JtcLearnerStatus', 'CommandTiming')


def topic(name: str) -> str:
    """Test topic of message ``name``."""
    return f'test_interfaces/{name.lower()}'


def samples() -> dict[str, Any]:
    """One rclpy message of each ilc_interfaces type, by type name."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from ilc_interfaces.msg import (CommandTiming, Feedforward, JtcLearnerStatus, LearnerStatus,
                                    LffcParameters, LockstepHealth, Signal, TrialData,
                                    TrialStart)

    def header(sec: int) -> Header:
        return Header(stamp=Time(sec=sec, nanosec=250_000_000), frame_id='')

    n = 5
    t = np.arange(n) * 1e-3
    signals = [Signal(name='t', joint='', unit='s', values=array.array('d', t)),
               Signal(name='e', joint='slider', unit='m',
                      values=array.array('d', [0.5, -0.25, 1e-6, 0.0, -3.0]))]
    health = LockstepHealth(valid=False, lost=1, duplicates=2, stale=3, bad=4,
                            commands_on_time=9990, commands_late=9, commands_missing=1,
                            latency_p50_s=7e-4, latency_p99_s=4.25e-3,
                            latency_max_s=math.nan)
    return {
        'Signal': signals[1],
        'LockstepHealth': health,
        'TrialData': TrialData(header=header(10), trial=3, phase=TrialData.PHASE_ILC,
                               dt_s=1e-3, samples=n, joint_names=['slider'],
                               signals=signals, health=health),
        'Feedforward': Feedforward(header=header(11), trial=4, joint_names=['a', 'b'],
                                   unit='A', samples=2,
                                   values=array.array('d', [0.125, -0.5, 2.0, 3.0]),
                                   learning_state=Feedforward.FROZEN, best_trial=2,
                                   law='pd_type'),
        'LearnerStatus': LearnerStatus(header=header(12),
                                       learning_state=Feedforward.LEARNING, next_trial=4,
                                       best_trial=-1, best_max_abs_error_m=1.5e-6,
                                       last_max_abs_error_m=2.5e-3, frozen_at_trial=-1,
                                       law='pd_type', current_limit_active_samples=17,
                                       event='learned trial 3', joint_names=['a', 'b'],
                                       best_max_abs_error_per_joint_m=array.array(
                                           'd', [1.5e-6, 1.25e-6]),
                                       last_max_abs_error_per_joint_m=array.array(
                                           'd', [2.5e-3, math.nan])),
        'LffcParameters': LffcParameters(header=header(13), trial=1, sample=9999,
                                         joint_names=['a', 'b'],
                                         a_m=array.array('d', [0.0539, 0.125]),
                                         b_m=array.array('d', [0.485, 0.5]),
                                         c_m=array.array('d', [0.101, 0.0]),
                                         d_m=array.array('d', [-0.339, 1.0])),
        'TrialStart': TrialStart(header=header(14), trial=5, seq=6, samples=10000,
                                 phase=TrialData.PHASE_LFFC),
        'JtcLearnerStatus': JtcLearnerStatus(
            header=header(15), state=JtcLearnerStatus.RUNNING,
            event=JtcLearnerStatus.EVENT_REFUSED, event_trial=2, next_trial=2, iterations=5,
            refusals=1, reason="joint_states names ['elbow'] do not match",
            joint_names=['slider'], last_trial=1, last_max_abs_error_m=math.nan,
            last_max_abs_error_per_joint_m=array.array('d', [math.nan]), samples=2010,
            duplicates=3, late_spacings=4,
            spacing_mean_s=1e-3, spacing_std_s=6.25e-5, spacing_p99_s=1.5e-3,
            spacing_max_s=0.0078125, missing_head_s=0.0, missing_tail_s=0.5e-3),
        'CommandTiming': CommandTiming(
            header=header(16), trial=7, complete=True, dt_s=2e-3, samples=1000,
            commands_on_time=990, commands_late=8, commands_missing=2, commands_duplicate=1,
            latency_p50_s=6.25e-4, latency_p99_s=3.5e-3, latency_max_s=math.nan,
            wake_late_max_s=0.015625),
    }


def assert_same(expected: Any, got: Any, where: str = 'msg') -> None:
    """``got`` (any decoder's object: rclpy, rosbags, mcap-ros2) holds ``expected``'s
    values, field by field (NaN equals NaN, floats exactly).
    """
    if hasattr(expected, 'get_fields_and_field_types'):
        for name in expected.get_fields_and_field_types():
            assert hasattr(got, name), f'{where}: no field {name!r}'
            assert_same(getattr(expected, name), getattr(got, name), f'{where}.{name}')
    elif isinstance(expected, (list, tuple, array.array, np.ndarray)):
        got_list = list(got)
        assert len(got_list) == len(expected), \
            f'{where}: length {len(got_list)} != {len(expected)}'
        for i, (e, g) in enumerate(zip(expected, got_list)):
            assert_same(e, g, f'{where}[{i}]')
    elif isinstance(expected, float):
        assert (math.isnan(expected) and math.isnan(got)) or float(got) == expected, \
            f'{where}: {got!r} != {expected!r}'
    else:
        assert got == expected, f'{where}: {got!r} != {expected!r}'
