"""pd_controller's pure parts: the one-Δu-per-trial rule (feedforward_book), the
pending start and arming (pd_arming) and the trial report (pd_trial_report).
"""
from __future__ import annotations

import math

import numpy as np

from ilc_controller.feedforward_book import FEEDFORWARDS_HELD, FeedforwardBook, Offer
from ilc_controller.lffc import MRASFeedforward
from ilc_controller.pd_arming import Arming, ArmingDesk
from ilc_controller.pd_controller_params import PARAMETERS, build_trial_controller
from ilc_controller.pd_trial_report import (diagnostic_counts, done_message, error_peaks,
                                            lffc_text, trial_stamp)
from ilc_controller.trial_record import Phase
from ilc_motion_common.lockstep import LockstepCounters


def _ff(value: float, n: int = 5) -> np.ndarray:
    return np.full((1, n), value)


def test_the_first_feedforward_stands_a_repeat_is_counted_a_different_one_refused() -> None:
    book = FeedforwardBook()
    first = _ff(0.1)
    assert book.offer(3, first) is Offer.FIRST
    assert book.offer(3, first.copy()) is Offer.REPEAT
    assert book.offer(3, _ff(0.2)) is Offer.REFUSED
    assert book.offer(3, _ff(0.2)) is Offer.REFUSED
    assert (book.refused(3), book.repeated(3)) == (2, 1)
    np.testing.assert_array_equal(book.held[3], first)
    first[0, 0] = 9.0                                  # the book holds a copy
    assert book.held[3][0, 0] == 0.1


def test_the_newest_tags_are_held_and_arming_drops_the_older() -> None:
    book = FeedforwardBook()
    for k in range(FEEDFORWARDS_HELD + 2):
        book.offer(k, _ff(float(k)))
    assert sorted(book.held) == list(range(2, FEEDFORWARDS_HELD + 2))
    assert book.take(1) is None
    assert book.take(3) is not None
    assert sorted(book.held) == list(range(3, FEEDFORWARDS_HELD + 2))


def test_a_new_reference_length_drops_the_feedforwards_that_do_not_fit() -> None:
    book = FeedforwardBook()
    book.offer(0, _ff(0.0, 5))
    book.offer(1, _ff(0.0, 7))
    assert book.drop_other_lengths(7) == [(0, 5)]
    assert sorted(book.held) == [1]


def test_the_counts_of_earlier_trials_are_forgotten_when_a_trial_is_done() -> None:
    book = FeedforwardBook()
    for k in (1, 2):
        book.offer(k, _ff(0.1))
        book.offer(k, _ff(0.2))
    book.trial_done(2)
    assert (book.refused(1), book.refused(2)) == (0, 1)


def test_a_start_with_an_unknown_phase_or_a_replayed_seq_is_refused() -> None:
    desk = ArmingDesk(keyed=True)
    kind, text = desk.start(0, 1, 99) or ('', '')
    assert kind == 'phase' and 'phase 99' in text
    assert desk.start(0, 1, int(Phase.PD)) is None
    assert desk.attempt == 1
    assert (desk.start(1, 1, int(Phase.ILC)) or ('',))[0] == 'replay'
    assert ArmingDesk(keyed=False).start(0, 0, int(Phase.PD)) is None


def test_a_start_waits_for_the_reference_and_its_feedforward() -> None:
    desk = ArmingDesk(keyed=False)
    assert desk.take() is None
    desk.start(2, 5, int(Phase.LFFC))
    assert 'reference' in str(desk.take())
    desk.reference = object()
    desk.feedforwards.offer(3, _ff(0.1))
    assert 'tagged 2' in str(desk.take())
    desk.feedforwards.offer(2, _ff(0.2))
    got = desk.take()
    assert isinstance(got, Arming) and (got.trial, got.phase) == (2, Phase.LFFC)
    assert got.delta_u[0, 0] == 0.2 and desk.pending is None


def test_the_trial_report() -> None:
    e = np.array([[0.1, -0.3, math.nan], [math.nan, math.nan, math.nan]])
    peaks = error_peaks(('a', 'b'), e)
    assert peaks['a'] == 0.3 and math.isnan(peaks['b'])
    assert trial_stamp(3, 1_500_000_000) == (4, 500_000_000)
    assert diagnostic_counts(1, 2, 3, 4)['late_states_dropped'] == 3
    c = LockstepCounters()
    assert done_message(0, 1e-3, c)[0] == 'info'
    c.dup += 1
    assert done_message(0, 1e-3, c)[0] == 'warn'
    c.lost += 1
    assert done_message(0, 1e-3, c)[0] == 'error'
    assert lffc_text(('x',), [MRASFeedforward()]).startswith('a_m 0 ')


def test_the_trial_controller_from_the_default_parameters() -> None:
    p = {s.name: s.default for s in PARAMETERS}
    tc = build_trial_controller(p)
    assert tc.joint_names == tuple(p['joint_names'])
    assert tc.current_limit_a == p['current_limit_a']
    assert tc.pd.command(1.0, 0.0) == p['kp_a_per_m']
