"""PD law by hand."""

from __future__ import annotations

import math

import pytest

from ilc_controller.pd import PDController


def test_pd_law_by_hand():
    pd = PDController(207.8, 4.10)
    # e = 2 mm, ė = r_dot - v = 0.5 - 0.6 = -0.1 m/s
    assert pd.command(2e-3, 0.5 - 0.6) == pytest.approx(207.8 * 2e-3 - 4.10 * 0.1, rel=1e-15)
    assert pd.command(0.0, 0.0) == 0.0
    assert pd.command(-1e-3, 0.0) == pytest.approx(-0.2078)
    assert pd.command(0.0, 1.0) == pytest.approx(4.10)


def test_gains_are_stored_and_validated():
    pd = PDController(1, 2)
    assert (pd.kp_a_per_m, pd.kd_as_per_m) == (1.0, 2.0)
    assert 'kp_a_per_m=1.0' in repr(pd)
    for kp, kd, field in ((-1.0, 0.0, 'kp_a_per_m'), (1.0, math.nan, 'kd_as_per_m'),
                          (math.inf, 0.0, 'kp_a_per_m'), ('x', 0.0, 'kp_a_per_m')):
        with pytest.raises(ValueError, match=field):
            PDController(kp, kd)
