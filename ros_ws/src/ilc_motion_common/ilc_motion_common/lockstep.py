"""Lockstep health of a trial: lost, duplicate, stale and bad plant states.

Pure Python (no rclpy). pd_controller counts, per trial, every state that is not
the one it expects, and publishes the counts in the trial data's
``ilc_interfaces/LockstepHealth`` (``health.valid``, ``lost``, ``duplicates``,
``stale``, ``bad``; :meth:`LockstepCounters.health`) and on ``/diagnostics``, so
the learner, the orchestrator, the recorder and any ROS tool see them:

- ``lost``: samples never received. State m arrived while the controller expected
  n < m: samples n .. m−1 are lost (set to NaN in the trial data), state m is
  answered so the lockstep loop goes on. Makes the trial **invalid**.
- ``dup``: a repeat of the state just answered (the plant resending state 0 while
  discovery completes is normal); answered again with the same command. A repeat
  whose position or velocity differs from the first copy is counted in ``bad`` and
  makes the trial invalid (two plants on one topic?).
- ``stale``: a state older than the last one answered, or past the trial's end:
  ignored.
- ``bad``: a state with non-finite or missing position / velocity, a stamp off the
  n·dt grid, or a conflicting duplicate: not answered, not stored.

``valid = false`` when ``lost > 0`` or a conflicting duplicate was seen: the learner
does not learn from such a trial (logs it, keeps Δu_k, expects trial k again).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

from .array_codec import Health


@dataclass
class LockstepCounters:
    """Per-trial counts of unexpected states (see the module docstring)."""

    lost: int = 0
    dup: int = 0
    stale: int = 0
    bad: int = 0
    conflicts: int = 0      # conflicting duplicates (also counted in ``bad``)

    def reset(self) -> None:
        for f in fields(self):
            setattr(self, f.name, 0)

    @property
    def valid(self) -> bool:
        """A trial may be learned from: nothing lost, no conflicting duplicate."""
        return self.lost == 0 and self.conflicts == 0

    @property
    def clean(self) -> bool:
        """Nothing unexpected at all."""
        return not (self.lost or self.dup or self.stale or self.bad)

    def health(self) -> Health:
        """The counts as published in the trial data (``LockstepHealth``)."""
        return Health(self.valid, self.lost, self.dup, self.stale, self.bad)

    def summary(self) -> str:
        """One line for the log: ``lost 0, duplicates 0, stale 0, bad 0``."""
        return (f'lost {self.lost}, duplicates {self.dup}, stale {self.stale}, '
                f'bad {self.bad}')
