"""bag_policy.check_bag: a bag is complete only when every topic's count is."""
from __future__ import annotations

from pathlib import Path

import pytest
from rich.console import Console

from ilc_motion.bag_policy import check_bag
from ilc_motion.errors import ExperimentError
from ilc_motion.bag_rules import BagSummary, trial_message_counts

N, DT_NS = 5, 1_000_000
#: one latched feed-forward and learner status replayed at bag start
NEEDED = trial_message_counts(N, {'ilc/feedforward': 1, 'ilc/learner_status': 1})


def _summary(trial_data: int = 1, feedforwards: int = 2, lost_ff: int = 0) -> BagSummary:
    states = {divmod(n * DT_NS, 10**9) for n in range(N + 1)}
    commands = {divmod(n * DT_NS, 10**9) for n in range(N)}
    return BagSummary(
        path=Path('bag'), stamp_sets={'/slider/state': states, '/slider/command': commands},
        counts={'/slider/state': N + 1, '/slider/command': N, '/ilc/trial_data': trial_data,
                '/ilc/feedforward': feedforwards, '/trial/start': 1, '/reference': 1,
                '/ilc/learner_status': 2},
        messages_lost={'/ilc/feedforward': lost_ff} if lost_ff else {})


def _check(summary: BagSummary, strict: bool = False) -> tuple[bool, int, str | None]:
    return check_bag(3, Path('bag'), summary, N, DT_NS, lambda t: '/' + t, strict,
                     Console(quiet=True), NEEDED)


def test_every_sample_and_every_once_per_trial_message_make_it_complete() -> None:
    assert _check(_summary()) == (True, N + 1, None)
    # foreign feed-forwards lost by DDS while ours are all in: still complete
    assert _check(_summary(lost_ff=830))[0] is True


def test_a_missing_feedforward_or_trial_data_makes_it_incomplete() -> None:
    complete, _, message = _check(_summary(feedforwards=1, lost_ff=335))
    assert not complete and '1 of the 2 ilc/feedforward' in message
    assert 'DDS reported 335 lost' in message
    complete, _, message = _check(_summary(trial_data=0))
    assert not complete and 'ilc/trial_data' in message
    with pytest.raises(ExperimentError, match='ilc/feedforward'):
        _check(_summary(feedforwards=0), strict=True)
