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


@pytest.mark.parametrize('kwargs', [dict(patience=-1), dict(patience=1.5), dict(bound_m=-1.0),
                                    dict(bound_factor=math.inf), dict(tolerance=math.nan)])
def test_settings_validation(kwargs):
    with pytest.raises(ValueError, match='DivergenceSettings'):
        DivergenceSettings(**kwargs)
