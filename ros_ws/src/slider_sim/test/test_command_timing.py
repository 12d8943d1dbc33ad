"""Counting rules of a wall-clock trial (ilc_motion_common.command_timing) from given
arrival times, the learner's refusal threshold, and the sample deadlines
(slider_sim.sample_clock). No clocks are read: every time is given.
"""
from __future__ import annotations

import math

import pytest

from ilc_motion_common.command_timing import (NOT_ARRIVED, CommandTiming, classify_commands,
                                              timing_refusal)
from slider_sim.sample_clock import SampleClock

DT = 1_000_000  # 1 ms [ns]
T0 = 5_000_000_000


def test_on_time_late_missing_by_the_next_sample_deadline() -> None:
    # state n sent at t0 + n·dt + 50 µs; command n due before t0 + (n+1)·dt
    sent = [T0 + n * DT + 50_000 for n in range(5)]
    arrival = [
        T0 + 0 * DT + 300_000,       # 0: 250 µs latency, on time
        T0 + 2 * DT - 1,             # 1: 1 ns before sample 2 is due: on time
        T0 + 3 * DT,                 # 2: exactly when sample 3 is due: late
        NOT_ARRIVED,                 # 3: never
        T0 + 9 * DT + 50_000,        # 4: 4 ms after its deadline: late
    ]
    t = classify_commands(T0, DT, sent, arrival, tolerance_ns=0)
    assert (t.commands_on_time, t.commands_late, t.commands_missing) == (2, 2, 1)
    assert t.commands_on_time + t.commands_late + t.commands_missing == t.samples == 5
    latencies = sorted([250_000e-9, (2 * DT - 1 - DT - 50_000) * 1e-9,
                        (DT - 50_000) * 1e-9, 5 * DT * 1e-9])
    assert t.latency_max_s == pytest.approx(latencies[-1], abs=1e-12)
    assert t.latency_p50_s == pytest.approx((latencies[1] + latencies[2]) / 2, abs=1e-12)
    assert t.miss_fraction == pytest.approx(3 / 5)


def test_jitter_within_one_sample_is_on_time_and_a_stall_is_late() -> None:
    # by default a command up to one sample past its deadline is jitter (on time): the
    # 5 % of commands a few µs late refused a quiet machine's DDS trials
    sent = [T0 + n * DT + 50_000 for n in range(100)]
    arrival = [T0 + (n + 1) * DT + 10_000 for n in range(100)]   # each 10 µs late
    arrival[40:46] = [T0 + 52 * DT] * 6                       # one stall of ~6 ms
    t = classify_commands(T0, DT, sent, arrival)
    assert (t.commands_on_time, t.commands_late, t.commands_missing) == (94, 6, 0)
    assert timing_refusal(t, 0.05) is not None and timing_refusal(t, 0.1) is None
    strict = classify_commands(T0, DT, sent, arrival, tolerance_ns=0)
    assert strict.commands_late == 100


def test_nothing_arrived_has_no_latency_and_every_command_missing() -> None:
    t = classify_commands(T0, DT, [T0 + n * DT for n in range(3)], [NOT_ARRIVED] * 3)
    assert (t.commands_on_time, t.commands_late, t.commands_missing) == (0, 0, 3)
    assert math.isnan(t.latency_p50_s) and math.isnan(t.latency_max_s)


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match='same length'):
        classify_commands(T0, DT, [0, 1], [0])
    with pytest.raises(ValueError, match='dt_ns'):
        classify_commands(T0, 0, [0], [0])


def test_refusal_threshold_is_strictly_above_the_fraction() -> None:
    at_limit = CommandTiming(1000, 990, 6, 4)
    assert timing_refusal(at_limit, 0.01) is None
    over = CommandTiming(1000, 989, 7, 4)
    why = timing_refusal(over, 0.01)
    assert why is not None and '7 late + 4 missing of 1000' in why
    assert timing_refusal(CommandTiming(0, 0, 0, 0), 0.0) is None


def test_sample_clock_deadlines_are_absolute() -> None:
    clock = SampleClock(DT, start_ns=T0)
    assert clock.due_ns(0) == T0 and clock.due_ns(7) == T0 + 7 * DT
    assert clock.sample_at(T0 + 7 * DT - 1) == 6
    assert clock.sample_at(T0 + 7 * DT) == 7
    with pytest.raises(ValueError):
        SampleClock(0)
