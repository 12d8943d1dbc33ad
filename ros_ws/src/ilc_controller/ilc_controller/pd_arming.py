"""What pd_controller arms a trial from (pure Python, no rclpy): the pending
``trial/start`` (trial k, its phase, its attempt), the latest reference and Δu_k from
the :class:`ilc_controller.feedforward_book.FeedforwardBook`; ``pd_controller_node``
feeds the messages in and logs what it decides.

A trial/start with a phase pd_controller does not run is refused; with the graph key,
so is one whose seq is not above the last accepted one (a replay). An accepted start
begins an attempt of trial k, its seq the attempt id. The trial is armed once the
reference and Δu_k are both here; until then the start waits.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ilc_controller.feedforward_book import FeedforwardBook
from ilc_controller.trial_record import Phase
from ilc_motion_common.array_codec import PHASE_NAMES

__all__ = ['PHASES_RUN', 'Arming', 'ArmingDesk']

#: Phases a trial/start may ask for (PD, ILC and EXCITATION run the same code:
#: u = u_fb + Δu_k).
PHASES_RUN = tuple(Phase)


class Arming(NamedTuple):
    """A trial ready to arm: trial k, the reference, Δu_k [A], its phase."""

    trial: int
    reference: Any
    delta_u: np.ndarray
    phase: Phase


class ArmingDesk:
    """The pending start, the reference and the feed-forwards of the next trial.

    ``keyed``: the graph key is set (a trial/start seq must grow). Attributes for the
    caller: ``feedforwards``, ``reference`` (None until one arrives), ``pending``
    (trial k of the start not yet armed, or None), ``phase``, ``attempt`` (the seq of
    the last accepted start).
    """

    def __init__(self, keyed: bool) -> None:
        self.feedforwards = FeedforwardBook()
        self.reference: Any = None
        self.pending: int | None = None
        self.phase = Phase.PD
        self.attempt = 0
        self._keyed = keyed
        self._start_seq = 0          # seq of the last trial/start accepted

    def start(self, k: int, seq: int, phase: int) -> tuple[str, str] | None:
        """Take a trial/start of trial k (seq, phase value): None when accepted, else
        (``'phase'`` | ``'replay'``, why it is refused).
        """
        if phase not in PHASES_RUN:
            return 'phase', (f'trial/start {k} refused: phase {phase} '
                             f'({PHASE_NAMES.get(phase, "unknown")}); pd_controller runs '
                             + ', '.join(f'{int(p)} ({PHASE_NAMES[p]})' for p in PHASES_RUN))
        if self._keyed and seq <= self._start_seq:
            return 'replay', f'trial {k}: seq {seq} already used (a replay)'
        self._start_seq = seq
        self.pending = k
        self.phase = Phase(phase)
        self.attempt = seq
        return None

    def take(self) -> Arming | str | None:
        """The pending trial once its reference and Δu_k are here (no longer pending
        then); the text of what it waits for; None with no trial pending.
        """
        k = self.pending
        if k is None:
            return None
        ref = self.reference
        if ref is None:
            return f'trial {k}: waiting for the reference'
        ff = self.feedforwards.take(k)
        if ff is None:
            return (f'trial {k}: waiting for the feed-forward tagged {k} '
                    f'(have {sorted(self.feedforwards.held)}); states are ignored until it '
                    'arrives')
        self.pending = None
        return Arming(k, ref, ff, self.phase)
