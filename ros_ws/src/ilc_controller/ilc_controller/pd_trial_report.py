"""What pd_controller reports of a finished trial (pure Python / numpy, no rclpy): the
error peaks, the trial data's stamp, the extra counters of its /diagnostics status and
its log lines; ``pd_controller_node`` publishes and logs them.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ilc_controller.lffc import MRASFeedforward
from ilc_motion_common.lockstep import LockstepCounters

__all__ = ['error_peaks', 'trial_stamp', 'diagnostic_counts', 'done_message', 'lffc_text']

_NS_PER_S = 1_000_000_000


def error_peaks(joints: Sequence[str], e: np.ndarray) -> dict[str, float]:
    """The max |e| [m] of each joint's row of e = r − y (NaN at lost samples ignored; NaN
    for a joint with no received sample), by joint name.
    """
    return {j: float(np.nanmax(np.abs(row))) if np.any(np.isfinite(row)) else math.nan
            for j, row in zip(joints, e)}


def trial_stamp(n_samples: int, dt_ns: int) -> tuple[int, int]:
    """The trial data's stamp (sec, nanosec): the end of the trial, N·dt."""
    stamp_ns = n_samples * dt_ns
    return stamp_ns // _NS_PER_S, stamp_ns % _NS_PER_S


def diagnostic_counts(refused: int, repeated: int, late_states: int,
                      messages_refused: int) -> dict[str, int]:
    """The counters a trial's /diagnostics status adds to the lockstep ones."""
    return {'feedforwards_refused': refused, 'feedforwards_repeated': repeated,
            'late_states_dropped': late_states, 'messages_refused': messages_refused}


def done_message(trial: int, peak: float, counters: LockstepCounters) -> tuple[str, str]:
    """(severity 'info' | 'warn' | 'error', text) of the log line of a finished trial:
    info when clean, warn with unexpected states, error when invalid (lost samples).
    """
    if counters.valid:
        text = f'trial {trial} done: max |e| {peak:.3e} m; lockstep: {counters.summary()}'
        return ('info' if counters.clean else 'warn'), text
    return 'error', (
        f'trial {trial} INVALID (published with health.valid false, lost samples are '
        f'NaN; '
        f'the learner will not learn from it): max |e| {peak:.3e} m over the '
        f'received samples; lockstep: {counters.summary()}')


def lffc_text(joints: Sequence[str], lffcs: Sequence[MRASFeedforward]) -> str:
    """The LFFC parameters of every joint, for the log (no joint name for one joint)."""
    one = len(joints) == 1
    parts = []
    for joint, lffc in zip(joints, lffcs):
        a, b, c, d = lffc.parameters
        parts.append(('' if one else f'{joint}: ')
                     + f'a_m {a:.6g} A·s²/m, b_m {b:.6g} A·s/m, c_m {c:.6g} A, '
                     f'd_m {d:.6g} A')
    return '; '.join(parts)
