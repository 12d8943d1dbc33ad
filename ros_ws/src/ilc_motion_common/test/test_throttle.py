"""Throttle: which repeated log lines are due (ilc_motion_common.throttle)."""
from __future__ import annotations

from ilc_motion_common.throttle import Throttle


def test_the_first_lines_then_one_a_period() -> None:
    now = [0.0]
    throttle = Throttle(period_s=1.0, burst=3, clock=lambda: now[0])
    assert [throttle.due() for _ in range(5)] == [True, True, True, False, False]
    assert throttle.skipped == 2
    now[0] = 0.999
    assert not throttle.due()
    now[0] = 1.0
    assert throttle.due() and throttle.skipped == 0
    assert not throttle.due()
    assert throttle.calls == 8
    assert Throttle(burst=0, clock=lambda: 5.0).due()
