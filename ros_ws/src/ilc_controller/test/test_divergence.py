"""The learner's divergence guard (pure maths, no ROS)."""
import math

import numpy as np
import pytest

from ilc_controller.divergence import DivergenceGuard, DivergenceSettings


def du(value: float, n: int = 5) -> np.ndarray:
    return np.full(n, value)


def feed(guard: DivergenceGuard, peaks):
    """Observe trials 0, 1, ... with peaks[k] and Δu_k = k (a recognisable value)."""
    return [guard.observe(k, e, du(float(k))) for k, e in enumerate(peaks)]


def test_converging_trials_never_trip_and_track_the_best():
    guard = DivergenceGuard()
    decisions = feed(guard, [7e-3, 2e-4, 5e-5, 1e-5, 2e-6])
    assert not any(d.frozen for d in decisions)
    assert guard.best_trial == 4 and guard.best_max_abs_error_m == 2e-6
    np.testing.assert_array_equal(guard.best_delta_u, du(4.0))


def test_three_consecutive_growths_trip_and_give_the_best_delta_u():
    guard = DivergenceGuard(DivergenceSettings(patience=3))
    decisions = feed(guard, [7e-3, 1e-4, 2e-5, 3e-5, 4e-5])   # grows at 3, 4
    assert not decisions[-1].frozen and decisions[-1].growth_run == 2
    d = guard.observe(5, 5e-5, du(5.0))                          # third growth
    assert d.frozen and d.tripped_now
    assert d.best_trial == 2 and d.best_max_abs_error_m == 2e-5
    np.testing.assert_array_equal(d.best_delta_u, du(2.0))
    assert 'grew in 3 consecutive trials' in d.reason and 'trial 2' in d.reason
    # Stays frozen, best unchanged, even if a later trial looks better.
    d = guard.observe(6, 1e-9, du(6.0))
    assert d.frozen and not d.tripped_now and d.best_trial == 2
    assert guard.tripped_at == 5


def test_a_dip_resets_the_growth_run():
    guard = DivergenceGuard(DivergenceSettings(patience=3))
    decisions = feed(guard, [1e-3, 2e-3, 3e-3, 2.5e-3, 2.6e-3, 2.7e-3])
    assert [d.growth_run for d in decisions] == [0, 1, 2, 0, 1, 2]
    assert not guard.frozen


def test_tolerance_ignores_small_growth():
    guard = DivergenceGuard(DivergenceSettings(patience=2, tolerance=0.2))
    feed(guard, [1e-3, 1.1e-3, 1.2e-3, 1.3e-3])     # +10 % steps: below tolerance
    assert not guard.frozen
    guard.observe(4, 2e-3, du(4.0))
    guard.observe(5, 3e-3, du(5.0))
    assert guard.frozen and guard.best_trial == 0


def test_relative_bound_trips_at_once():
    guard = DivergenceGuard(DivergenceSettings(patience=0, bound_factor=10.0))
    feed(guard, [1e-3, 5e-4])
    assert guard.bound_m == pytest.approx(1e-2)
    d = guard.observe(2, 1.1e-2, du(2.0))
    assert d.frozen and d.tripped_now and d.best_trial == 1
    assert 'exceeds the bound' in d.reason


def test_absolute_bound_overrides_the_factor():
    guard = DivergenceGuard(DivergenceSettings(bound_m=1e-3, bound_factor=10.0))
    assert guard.bound_m == 1e-3
    feed(guard, [5e-4])
    d = guard.observe(1, 2e-3, du(1.0))
    assert d.frozen and d.best_trial == 0
    np.testing.assert_array_equal(d.best_delta_u, du(0.0))


def test_non_finite_error_trips():
    guard = DivergenceGuard(DivergenceSettings(patience=0, bound_factor=0.0))
    feed(guard, [1e-3])
    d = guard.observe(1, math.nan, du(1.0))
    assert d.frozen and 'not finite' in d.reason and d.best_trial == 0


def test_disabled_guard_never_trips():
    guard = DivergenceGuard(DivergenceSettings(patience=0, bound_factor=0.0))
    feed(guard, [1e-3 * 10 ** k for k in range(8)])
    assert not guard.frozen and guard.bound_m == math.inf


def test_best_delta_u_is_a_copy():
    guard = DivergenceGuard()
    d = du(1.0)
    guard.observe(0, 1e-3, d)
    d[:] = 99.0
    np.testing.assert_array_equal(guard.best_delta_u, du(1.0))


def test_replay_gives_the_same_decision():
    peaks = [7e-3, 1e-4, 2e-5, 3e-5, 4e-5, 5e-5, 6e-5]
    a, b = DivergenceGuard(), DivergenceGuard()
    feed(a, peaks)
    feed(b, peaks)
    assert (a.frozen, a.tripped_at, a.best_trial, a.reason) == \
        (b.frozen, b.tripped_at, b.best_trial, b.reason)


# ------------------------------------------------------------------ way out
def poisoned(settings: DivergenceSettings) -> DivergenceGuard:
    """Trials 0..2 converge (best: trial 2, Δu = 2), trial 3 is poisoned (bound)."""
    guard = DivergenceGuard(settings)
    feed(guard, [1e-3, 2e-4, 1e-4])
    d = guard.observe(3, 5.0, du(1e6))
    assert d.frozen and d.tripped_now and d.best_trial == 2
    return guard


def test_k_good_trials_at_the_best_delta_u_unfreeze():
    guard = poisoned(DivergenceSettings(unfreeze_after_trials=3, unfreeze_margin=0.5))
    d4 = guard.observe(4, 1e-4, du(2.0))
    d5 = guard.observe(5, 1.4e-4, du(2.0))        # within (1 + 0.5)·1e-4
    assert (d4.frozen, d4.good_run, d5.frozen, d5.good_run) == (True, 1, True, 2)
    d6 = guard.observe(6, 1e-4, du(2.0))
    assert d6.unfrozen_now and not d6.frozen and d6.good_run == 3
    assert (guard.reason, guard.tripped_at, guard.growth_run) == ('', None, 0)
    assert guard.best_trial == 2 and guard.auto_unfreezes == 1
    # Learning goes on: a better trial becomes the best again.
    d7 = guard.observe(7, 5e-5, du(7.0))
    assert not d7.frozen and not d7.unfrozen_now and d7.best_trial == 7


def test_a_bad_trial_while_frozen_resets_the_count():
    guard = poisoned(DivergenceSettings(unfreeze_after_trials=3, unfreeze_margin=0.5))
    guard.observe(4, 1e-4, du(2.0))
    guard.observe(5, 1e-4, du(2.0))
    d = guard.observe(6, 1.6e-4, du(2.0))         # above (1 + 0.5)·1e-4
    assert d.frozen and d.good_run == 0
    guard.observe(7, 1e-4, du(2.0))
    guard.observe(8, 1e-4, du(2.0))
    d = guard.observe(9, 1e-4, du(2.0) + 1e-9)    # not run with the best Δu
    assert d.frozen and d.good_run == 0
    d = guard.observe(10, math.nan, du(2.0))       # not finite
    assert d.frozen and d.good_run == 0
    for k in (11, 12):
        assert guard.observe(k, 1e-4, du(2.0)).frozen
    assert guard.observe(13, 1e-4, du(2.0)).unfrozen_now


def test_good_trial_must_be_within_the_bound():
    # bound_m 1e-4 is below (1 + margin)·best: the bound wins.
    guard = DivergenceGuard(DivergenceSettings(bound_m=1.2e-4, unfreeze_after_trials=1,
                                               unfreeze_margin=1.0))
    feed(guard, [1e-4])
    assert guard.observe(1, 1.0, du(1.0)).frozen
    assert guard.observe(2, 1.5e-4, du(0.0)).frozen
    assert guard.observe(3, 1.1e-4, du(0.0)).unfrozen_now


def test_a_divergent_law_unfreezes_at_most_max_unfreezes_times():
    s = DivergenceSettings(patience=2, unfreeze_after_trials=2, max_unfreezes=2)
    guard = DivergenceGuard(s)
    feed(guard, [1e-3, 1e-4])                      # best: trial 1, Δu = 1
    k, unfrozen = 2, []
    for _cycle in range(4):
        for growth in (2e-4, 4e-4):                # diverges every time it learns
            guard.observe(k, growth, du(float(k)))
            k += 1
        assert guard.frozen and guard.best_trial == 1
        for _ in range(2):                         # then two good trials at the best Δu
            unfrozen.append(guard.observe(k, 1e-4, du(1.0)).unfrozen_now)
            k += 1
    assert unfrozen == [False, True, False, True, False, False, False, False]
    assert guard.frozen and guard.auto_unfreezes == 2 and not guard.auto_unfreeze_left
    # A request still unfreezes (and does not count as an automatic one).
    assert guard.unfreeze(k) and not guard.frozen and guard.auto_unfreezes == 2


def test_no_automatic_unfreeze_when_k_is_zero():
    guard = poisoned(DivergenceSettings(unfreeze_after_trials=0))
    assert all(guard.observe(k, 1e-4, du(2.0)).frozen for k in range(4, 20))


def test_unfreeze_request():
    guard = DivergenceGuard()
    assert not guard.unfreeze(0) and guard.requests == []    # not frozen: nothing recorded
    guard = poisoned(DivergenceSettings(unfreeze_after_trials=0))
    guard.observe(4, 1e-4, du(2.0))
    assert guard.unfreeze(5) and guard.requests == [5]
    assert not guard.frozen and guard.best_trial == 2 and guard.good_run == 0
    assert not guard.unfreeze(5) and guard.requests == [5]
    d = guard.observe(5, 9e-5, du(2.0))
    assert not d.frozen and d.best_trial == 5


def _state(g: DivergenceGuard):
    return (g.frozen, g.reason, g.tripped_at, g.best_trial, g.best_max_abs_error_m,
            g.growth_run, g.good_run, g.auto_unfreezes, g.requests, g.history,
            None if g.best_delta_u is None else g.best_delta_u.tolist())


def test_replay_with_a_recorded_request_gives_the_same_state():
    s = DivergenceSettings(unfreeze_after_trials=2, max_unfreezes=1)
    live = DivergenceGuard(s)
    observations = []

    def observe(k, e, d):
        observations.append((k, e, d))
        live.observe(k, e, d)

    for k, e in enumerate([1e-3, 2e-4, 1e-4]):
        observe(k, e, du(float(k)))
    observe(3, 5.0, du(1e6))                         # trips
    observe(4, 1e-4, du(2.0))
    observe(5, 1e-4, du(2.0))                        # automatic unfreeze (the only one)
    assert not live.frozen
    observe(6, 6.0, du(6.0))                         # trips again
    observe(7, 1e-4, du(2.0))
    observe(8, 1e-4, du(2.0))                        # no automatic unfreeze left
    assert live.frozen and live.unfreeze(9)          # the request, before trial 9
    observe(9, 8e-5, du(2.0))
    observe(10, 7e-5, du(10.0))
    assert live.unfreeze(11) is False                # refused: not recorded
    observe(11, 9.0, du(11.0))                       # trips again
    assert live.frozen and live.unfreeze(12)         # a request after the last trial
    replayed = DivergenceGuard.replay(s, observations, live.requests)
    assert _state(replayed) == _state(live)
    # Without the request the replay differs: it is part of the state.
    assert _state(DivergenceGuard.replay(s, observations, [])) != _state(live)


@pytest.mark.parametrize('kwargs', [dict(patience=-1), dict(patience=1.5), dict(bound_m=-1.0),
                                    dict(bound_factor=math.inf), dict(tolerance=math.nan),
                                    dict(unfreeze_after_trials=-1), dict(max_unfreezes=True),
                                    dict(unfreeze_margin=-0.1)])
def test_settings_validation(kwargs):
    with pytest.raises(ValueError, match='DivergenceSettings'):
        DivergenceSettings(**kwargs)
