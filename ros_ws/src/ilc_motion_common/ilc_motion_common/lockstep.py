"""Lockstep health of a trial: lost, duplicate, stale and bad plant states.

Pure Python (no rclpy). pd_controller counts, per trial, every state that is not
the one it expects, and appends the counts to the trial data label
(``dim[0].label = "trial=<k>;signals=...;valid=1;lost=0;dup=0;stale=0;bad=0"``), so
the learner, the orchestrator and the recorder see them:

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

``valid=0`` when ``lost > 0`` or a conflicting duplicate was seen: the learner
does not learn from such a trial (logs it, keeps Δu_k, expects trial k again).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Mapping

#: Label keys, in the order they are appended.
COUNTER_KEYS: tuple[str, ...] = ('lost', 'dup', 'stale', 'bad')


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

    def label_fields(self) -> dict[str, int]:
        """``{'valid': 1, 'lost': 0, 'dup': 0, 'stale': 0, 'bad': 0}`` for the label."""
        out = {'valid': int(self.valid)}
        out.update((key, int(getattr(self, key))) for key in COUNTER_KEYS)
        return out

    def summary(self) -> str:
        """One line for the log: ``lost 0, duplicates 0, stale 0, bad 0``."""
        return (f'lost {self.lost}, duplicates {self.dup}, stale {self.stale}, '
                f'bad {self.bad}')


@dataclass(frozen=True)
class TrialHealth:
    """Lockstep health read back from a trial data label."""

    valid: bool
    counts: Mapping[str, int]
    reported: bool           # False: the label had no lockstep fields (old producer)

    def describe(self) -> str:
        return ', '.join(f'{key}={value}' for key, value in self.counts.items()) or 'no counters'


def health_from_label(fields_: Mapping[str, str]) -> TrialHealth:
    """Parse ``valid`` and the counters from label fields (``parse_label`` output).

    A label without them (a producer that predates the counters) counts as valid;
    a counter that is not a non-negative integer raises ValueError.
    """
    counts: dict[str, int] = {}
    for key in COUNTER_KEYS:
        if key in fields_:
            try:
                value = int(fields_[key])
            except ValueError:
                raise ValueError(f'label field {key}={fields_[key]!r} is not an integer') from None
            if value < 0:
                raise ValueError(f'label field {key}={value} is negative')
            counts[key] = value
    reported = 'valid' in fields_ or bool(counts)
    valid_field = fields_.get('valid', '1')
    if valid_field not in ('0', '1'):
        raise ValueError(f'label field valid={valid_field!r} is not 0 or 1')
    valid = valid_field == '1' and counts.get('lost', 0) == 0
    return TrialHealth(valid, counts, reported)
