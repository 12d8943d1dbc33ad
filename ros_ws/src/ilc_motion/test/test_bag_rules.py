"""bag_rules: the trial and attempt a sample's frame_id names, read from its CDR bytes,
and the rule that keeps a late sample of an aborted attempt out of the rerun's bag.
"""
from __future__ import annotations

import pytest

from ilc_motion.bag_rules import FrameTrials, frame_trial_attempt
from ilc_motion_common.joint_state_cdr import encode


def _state(frame_id: str) -> bytes:
    """A one-joint JointState's CDR bytes with this frame_id (stamp 1.5 s)."""
    return encode(1, 500_000_000, frame_id, ['slider'], [0.1], [0.0], [0.0])


@pytest.mark.parametrize('frame_id, expected', [
    ('7', (7, 0)), ('7:0123abcd', (7, 0)), ('7.3:0123abcd', (7, 3)), ('12.40', (12, 40)),
    ('', (None, 0)), ('x.2:ab', (None, 2)),
])
def test_the_frame_id_names_trial_and_attempt(frame_id: str,
                                              expected: tuple[int | None, int]) -> None:
    assert frame_trial_attempt(_state(frame_id)) == expected


def test_a_sample_of_an_aborted_attempt_is_named_no_trial_of_the_bag() -> None:
    trials = FrameTrials(min_attempt=3)   # the rerun is attempt 3 (or later) of trial 2
    assert trials(_state('2.1:ab')) == -1 and trials(_state('2.2:ab')) == -1
    assert trials(_state('2.3:ab')) == 2 and trials(_state('2.4:ab')) == 2
    assert trials(_state('2:ab')) == 2    # no attempt (a node run by hand): the bag's
    assert trials(_state('2.1:ab')) == -1   # remembered per frame_id, the same answer
    assert FrameTrials()(_state('2.1:ab')) == 2   # no rerun: every attempt counts
