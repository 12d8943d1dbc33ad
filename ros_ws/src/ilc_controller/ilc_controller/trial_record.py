"""What one trial of the lockstep loop is and leaves (pure Python / numpy, no rclpy):
its :class:`Phase`, the feedback law it runs (:class:`CommandLaw`), the states it did
not expect (:class:`StateFault`) and the finished trial (:class:`TrialRecord`);
:class:`ilc_controller.trial_controller.TrialController` runs it.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol, Sequence

import numpy as np

from ilc_motion_common.array_codec import PHASE_EXCITATION, PHASE_ILC, PHASE_LFFC, PHASE_PD
from ilc_motion_common.lockstep import LockstepCounters
from ilc_motion_common.topics import SLIDER_JOINT

from .lffc import PARAMETER_NAMES, MRASFeedforward

__all__ = ['Phase', 'LFFC_SIGNALS', 'CommandLaw', 'StateFault', 'TrialRecord',
           'lffc_parameter_signals']

#: The extra signals of an LFFC trial, after TRIAL_SIGNALS: u_lffc [A] and the
#: parameters a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A] used at each sample.
LFFC_SIGNALS: tuple[str, ...] = ('u_lffc',) + tuple(f'lffc_{p}' for p in PARAMETER_NAMES)


class Phase(IntEnum):
    """What a trial applies besides the PD: PD (Δu_0, zero), LFFC (u_lffc, not Δu_k),
    ILC (the learned Δu_k) or EXCITATION (the learner's Δu_k too: the model-free law's
    excitation input, applied exactly as in an ILC trial). The values are
    ``ilc_interfaces/TrialData``'s PHASE_* (:mod:`ilc_motion_common.array_codec`); the
    experiment plan decides each trial's phase and ``trial/start`` carries it.
    """

    PD = PHASE_PD
    LFFC = PHASE_LFFC
    ILC = PHASE_ILC
    EXCITATION = PHASE_EXCITATION


class CommandLaw(Protocol):
    """A feedback law: ``command(e [m], ė [m/s]) -> u_fb [A]`` (e.g. PDController)."""

    def command(self, e_m: float, e_dot_mps: float) -> float: ...


@dataclass(frozen=True)
class StateFault:
    """A state that was not the expected one, for the log.

    ``kind``: 'bad' (also a conflicting duplicate: 'conflict'), 'duplicate', 'stale'
    or 'lost'; ``text``: the log line; ``throttle``: a repeat of a flood (log it
    throttled). Duplicates and stale states are warnings, the others errors.
    """

    kind: str
    text: str
    throttle: bool = False


@dataclass(frozen=True)
class TrialRecord:
    """One finished (or abandoned) trial.

    ``signals``: ``ilc_motion_common.array_codec.TRIAL_SIGNALS`` t [s], r [m], y [m],
    v [m/s], e = r − y [m], u_fb [A], u_ff [A] (the feed-forward applied: Δu_k, or
    u_lffc in an LFFC trial), u [A] (the command sent, before the drive's saturation),
    then LFFC_SIGNALS in an LFFC trial; ``t`` has shape (N,), every other signal
    (n_joints, N) (row j = ``joint_names[j]``), NaN at lost samples.
    ``health``: the lockstep counters.
    """

    trial: int
    phase: Phase
    dt: float
    signals: dict[str, np.ndarray]
    health: LockstepCounters
    joint_names: tuple[str, ...] = (SLIDER_JOINT,)

    def joint_signals(self, j: int = 0) -> dict[str, np.ndarray]:
        """Joint j's signals as 1-D (N,) views (``t`` included)."""
        return {name: v if v.ndim == 1 else v[j] for name, v in self.signals.items()}

    @property
    def valid(self) -> bool:
        """The trial may be learned from (nothing lost, no conflicting duplicate)."""
        return self.health.valid


def lffc_parameter_signals(lffcs: Sequence[MRASFeedforward],
                           theta: Sequence[Sequence[tuple[float, ...]]],
                           n: int) -> dict[str, np.ndarray]:
    """The LFFC parameter signals of LFFC_SIGNALS[1:] (a_m [A·s²/m], b_m [A·s/m], c_m [A],
    d_m [A], (n_joints, N) each) from each joint's normalised θ at each of the n samples,
    converted exactly as :attr:`MRASFeedforward.parameters` does (NaN stays NaN).
    """
    cols = [np.empty((len(lffcs), n)) for _ in range(4)]
    for j, lffc in enumerate(lffcs):
        s = lffc.settings
        th = np.array(theta[j], dtype=np.float64).reshape(n, 4)
        cols[0][j] = th[:, 0] * (1.0 / float(s.acceleration_scale_mps2))
        cols[1][j] = th[:, 1] * (1.0 / float(s.velocity_scale_mps))
        cols[2][j] = th[:, 2]
        cols[3][j] = th[:, 3]
    return dict(zip(LFFC_SIGNALS[1:], cols))
