"""One trial's row of the summary (:class:`~ilc_motion.run_folder.TrialResult`) from its
signals, its bag's counts and, for a wall-clock trial, the plant's command timing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .run_folder import TrialResult

#: The command-timing figures (ilc_motion_common.command_timing.CommandTiming) a row keeps.
TIMING_FIELDS = ('commands_on_time', 'commands_late', 'commands_missing', 'latency_p50_s',
                 'latency_p99_s', 'latency_max_s')


@dataclass(frozen=True)
class BagCounts:
    """What a trial's closed bag holds: states and commands recorded, whether it holds
    the whole trial, its distinct state stamps, messages without the graph key's tag
    kept out.
    """

    states: int
    commands: int
    complete: bool
    states_distinct: int
    refused: int


def trial_result(k: int, r: np.ndarray, y: np.ndarray, joint_names: Sequence[str],
                 phase: int, wall_s: float, timing: Any, bag: BagCounts | None
                 ) -> TrialResult:
    """Trial k's row: max|e|, RMS and Σ|r − y| over every joint [m] (``r``, ``y``:
    (n_joints, N) [m]), max|e| per joint, the wall time to its data [s], the plan's
    ``phase`` (``array_codec.PHASE_*``; -1 unknown), the bag's counts (None without
    recording) and the command timing (None in lockstep).
    """
    from ilc_controller.metrics import joint_metrics, trial_metrics
    from ilc_motion_common.array_codec import PHASE_NAMES
    figures = trial_metrics(r, y)   # over every joint
    per_joint = {name: m.max_abs_error_m for name, m in zip(joint_names, joint_metrics(r, y))}
    timing_fields = {} if timing is None else {
        name: getattr(timing, name) for name in TIMING_FIELDS}
    return TrialResult(
        k, *figures, trial_wall_s=wall_s,
        states_recorded=None if bag is None else bag.states,
        commands_recorded=None if bag is None else bag.commands,
        bag_complete=None if bag is None else bag.complete,
        states_distinct=None if bag is None else bag.states_distinct,
        messages_refused=None if bag is None else bag.refused,
        phase=PHASE_NAMES.get(phase, '?'), max_abs_error_per_joint_m=per_joint,
        **timing_fields)
