"""bag_rules / bag_policy: a trial's bag is complete only when every recorded topic's
count is (trial start, reference, trial data, feed-forwards, learner statuses, an LFFC
trial's parameters, a wall-clock trial's command timing), not only states and commands.
"""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from rich.console import Console

from ilc_motion.bag_policy import bag_holds_trial, check_bag, trial_needs
from ilc_motion.bag_rules import (BagSummary, lffc_parameter_messages, short_counts,
                                  trial_message_counts)
from ilc_motion.recorder_topics import DEFAULT_TOPICS
from ilc_motion_common import topics
from ilc_motion_common.array_codec import PHASE_ILC, PHASE_LFFC, PHASE_PD

N, DT_NS = 10, 1_000_000
REPLAYED = {topics.FEEDFORWARD: 1, topics.LEARNER_STATUS: 1}


@pytest.mark.parametrize('n, every, expected', [
    (10_000, 100, 100),   # m = 100, 200, ..., 10,000 (= N)
    (10_001, 100, 101),   # ... and m = N = 10,001
    (5, 2, 3), (3, 5, 1), (1, 1, 1),
])
def test_an_lffc_trial_publishes_its_parameters_every_few_samples_and_at_the_end(
        n: int, every: int, expected: int) -> None:
    assert lffc_parameter_messages(n, every) == expected


def test_lffc_publish_every_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match='lffc_publish_every'):
        lffc_parameter_messages(10, 0)


def test_a_lockstep_ilc_trial_needs_one_of_each_and_one_more_than_replayed() -> None:
    assert trial_message_counts(N, REPLAYED) == {
        topics.TRIAL_START: 1, topics.REFERENCE: 1, topics.TRIAL_DATA: 1,
        topics.FEEDFORWARD: 2, topics.LEARNER_STATUS: 2}
    # nothing latched before the bag (the recorder had not received it yet): one each
    assert trial_message_counts(N, {})[topics.FEEDFORWARD] == 1
    assert trial_message_counts(N, {})[topics.LEARNER_STATUS] == 1


def test_lffc_and_wall_clock_trials_need_their_own_topics() -> None:
    counts = trial_message_counts(N, REPLAYED, lffc_every=4, wall_clock=True)
    assert counts[topics.LFFC_PARAMETERS] == 3 and counts[topics.COMMAND_TIMING] == 2


def test_every_recorded_topic_has_a_count_rule() -> None:
    """DEFAULT_TOPICS' stamped topics are checked on the grid, every other one here: a
    topic added to the recorder without a rule fails this test.
    """
    counted = set(trial_message_counts(N, REPLAYED, lffc_every=1, wall_clock=True))
    assert {spec.name for spec in DEFAULT_TOPICS if not spec.stamped} == counted


def test_short_counts_name_the_topic_and_both_counts() -> None:
    held = {topics.TRIAL_START: 1, topics.REFERENCE: 0, topics.FEEDFORWARD: 2}
    needed = {topics.TRIAL_START: 1, topics.REFERENCE: 1, topics.FEEDFORWARD: 3}
    assert short_counts(lambda t: held.get(t, 0), needed) == [
        (topics.REFERENCE, 0, 1), (topics.FEEDFORWARD, 2, 3)]
    assert short_counts(lambda t: 5, needed) == []   # more is not short


@pytest.mark.parametrize('phase, pd_params, lffc', [
    (PHASE_LFFC, {'lffc_publish_every': 4}, 3),
    (PHASE_LFFC, {}, 1),          # pd_controller's default (100 samples) for N = 10
    (PHASE_PD, {'lffc_publish_every': 4}, None),
    (PHASE_ILC, {'lffc_publish_every': 4}, None),
    (None, {'lffc_publish_every': 4}, None),
])
def test_only_an_lffc_trial_needs_lffc_parameters(phase: int | None, pd_params: dict,
                                                  lffc: int | None) -> None:
    assert trial_needs(N, REPLAYED, phase, pd_params).get(topics.LFFC_PARAMETERS) == lffc


def _whole(needed: dict[str, int]) -> BagSummary:
    """A bag of a trial of N samples holding every state, command and needed message."""
    states = {divmod(n * DT_NS, 10**9) for n in range(N + 1)}
    commands = {divmod(n * DT_NS, 10**9) for n in range(N)}
    counts = {'/' + topic: count for topic, count in needed.items()}
    counts.update({'/slider/state': N + 1, '/slider/command': N})
    return BagSummary(path=Path('bag'), counts=counts,
                      stamp_sets={'/slider/state': states, '/slider/command': commands})


NEEDED = trial_message_counts(N, REPLAYED, lffc_every=4, wall_clock=True)


def _check(summary: BagSummary, wall_clock: bool = True) -> tuple[bool, int, str | None]:
    return check_bag(2, Path('bag'), summary, N, DT_NS, lambda t: '/' + t, False,
                     Console(quiet=True), NEEDED, wall_clock)


@pytest.mark.parametrize('topic', sorted(NEEDED))
def test_a_bag_short_of_any_topic_is_incomplete_and_says_which(topic: str) -> None:
    assert _check(_whole(NEEDED)) == (True, N + 1, None)
    summary = _whole(NEEDED)
    summary.counts['/' + topic] -= 1
    summary.messages_lost['/' + topic] = 7
    complete, _, message = _check(summary)
    assert not complete
    assert f'{NEEDED[topic] - 1} of the {NEEDED[topic]} {topic} message(s)' in message
    assert 'DDS reported 7 lost' in message


def test_the_wait_for_a_whole_bag_waits_for_every_topic() -> None:
    held = {'/' + topic: count for topic, count in NEEDED.items()}
    recorder = SimpleNamespace(bag_count=lambda t: held.get('/' + t, 0),
                               bag_on_grid=lambda topic, dt_ns, count: count)
    assert bag_holds_trial(recorder, DT_NS, N, NEEDED, wall_clock=True)
    for topic in NEEDED:
        held['/' + topic] -= 1
        assert not bag_holds_trial(recorder, DT_NS, N, NEEDED, wall_clock=True), topic
        held['/' + topic] += 1
