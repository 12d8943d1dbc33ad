"""The feed-forwards pd_controller holds between trials, and which one a trial takes
(pure Python / numpy, no rclpy; ``pd_controller_node`` logs what it decides).

Held: Δu_k [A] by trial tag k, the newest :data:`FEEDFORWARDS_HELD` tags; one tagged
for another trial than the pending one is held for it and never displaces the one the
pending trial needs. Arming trial k drops the tags below k.

One Δu per trial: the first valid feed-forward tagged k stands for trial k (its reruns
included); a different one tagged k later is refused and counted
(``feedforwards_refused`` in the trial's /diagnostics status); the same values again
(a latched re-delivery, byte-identical) are taken as the same Δu_k and counted
(``feedforwards_repeated``). The first Δu of the newest
:data:`FEEDFORWARDS_REMEMBERED` tags is remembered (its digest).
"""
from __future__ import annotations

import hashlib
from enum import Enum

import numpy as np

__all__ = ['FEEDFORWARDS_HELD', 'FEEDFORWARDS_REMEMBERED', 'Offer', 'FeedforwardBook']

#: Feed-forwards held at once, one per trial tag (the newest tags are kept).
FEEDFORWARDS_HELD = 4
#: Trials whose first valid Δu is remembered (its digest), to refuse a different one.
FEEDFORWARDS_REMEMBERED = 64


class Offer(Enum):
    """What became of a valid feed-forward offered for trial k."""

    FIRST = 'first'        # the first Δu_k: held
    REPEAT = 'repeat'      # the same values again: held (again), counted
    REFUSED = 'refused'    # different from the first Δu_k: not held, counted


class FeedforwardBook:
    """The feed-forwards held by tag and the one-Δu-per-trial rule.

    ``held``: Δu_k [A], (n_joints, N) arrays by tag k (read-only for the caller).
    """

    def __init__(self) -> None:
        self.held: dict[int, np.ndarray] = {}
        self._first: dict[int, bytes] = {}     # digest of the first valid Δu_k by tag k
        self._refused: dict[int, int] = {}     # different ones refused, by tag k
        self._repeated: dict[int, int] = {}    # the same Δu_k again, by tag k

    def offer(self, k: int, values: np.ndarray) -> Offer:
        """Offer Δu_k ``values`` [A] (already checked valid): held unless it differs
        from the first valid one tagged k (:attr:`Offer.REFUSED`, counted).
        """
        digest = hashlib.blake2b(values.tobytes(), digest_size=16).digest()
        first = self._first.get(k)
        if first is None:
            self._first[k] = digest
            for old in sorted(self._first)[:-FEEDFORWARDS_REMEMBERED]:
                del self._first[old]
            verdict = Offer.FIRST
        elif first == digest:
            self._repeated[k] = self._repeated.get(k, 0) + 1
            verdict = Offer.REPEAT
        else:
            self._refused[k] = self._refused.get(k, 0) + 1
            return Offer.REFUSED
        self.held[k] = values.copy()
        for old in sorted(self.held)[:-FEEDFORWARDS_HELD]:
            del self.held[old]
        return verdict

    def refused(self, k: int) -> int:
        """Different feed-forwards tagged k refused so far."""
        return self._refused.get(k, 0)

    def repeated(self, k: int) -> int:
        """Repeats of the first Δu_k taken so far."""
        return self._repeated.get(k, 0)

    def take(self, k: int) -> np.ndarray | None:
        """The Δu_k to arm trial k with (None: not here yet); the tags below k are
        dropped once it is.
        """
        ff = self.held.get(k)
        if ff is not None:
            for old in [j for j in self.held if j < k]:
                del self.held[old]
        return ff

    def drop_other_lengths(self, n: int) -> list[tuple[int, int]]:
        """Drop the held feed-forwards without n values per joint (a new reference of
        N = n samples); return (tag, values per joint) of each dropped.
        """
        dropped = [(k, ff.shape[1]) for k, ff in self.held.items() if ff.shape[1] != n]
        for k, _ in dropped:
            del self.held[k]
        return dropped

    def trial_done(self, k: int) -> None:
        """Trial k was published: forget the counts of the trials before it."""
        for counts in (self._refused, self._repeated):
            for old in [j for j in counts if j < k]:
                del counts[old]
