"""Jittered stamps, dropped samples and gaps (ilc_controller.resample): the samples are
put on the driver's clock estimated from the stamps, and grid samples filled across
missing ones are marked (the learner does not learn from them).
"""
from __future__ import annotations

import numpy as np

from ilc_controller.resample import ResampleSettings, driver_clock, resample_joint_states

DT = 0.001


def _samples(jitter_s: float, drop: float, gap: tuple[float, float] | None, seed: int = 3):
    """A 1 kHz driver 0.3 ms off the grid, y = sin(20 t): (stamps, y, v, true tick times)."""
    rng = np.random.default_rng(seed)
    ticks = -0.0097 + np.arange(700) * DT
    keep = rng.uniform(size=ticks.size) >= drop
    if gap is not None:
        keep &= ~((ticks >= gap[0]) & (ticks < gap[1]))
    ticks = ticks[keep]
    stamps = ticks + rng.uniform(-jitter_s, jitter_s, ticks.size)
    return stamps, np.sin(20 * ticks), 20 * np.cos(20 * ticks), ticks


def test_the_driver_clock_removes_the_stamp_jitter() -> None:
    stamps, y, v, ticks = _samples(0.0002, 0.01, None)
    clock = driver_clock(stamps, DT)
    assert clock is not None
    fit, period = clock
    assert abs(period - DT) < 1e-7
    assert np.max(np.abs(fit - ticks)) < 2e-5          # the jitter is ±2e-4 s
    grid = np.arange(600) * DT
    on_clock = resample_joint_states(stamps, ['j'], y, v, grid, ['j'], ResampleSettings(0.02))
    as_stamped = resample_joint_states(stamps, ['j'], y, v, grid, ['j'],
                                       ResampleSettings(0.02, stamp_grid='stamps'))
    truth = np.sin(20 * grid)
    good = ~on_clock.filled
    err_clock = np.max(np.abs(on_clock.position[0, good] - truth[good]))
    err_stamps = np.max(np.abs(as_stamped.position[0, good] - truth[good]))
    assert err_clock < 5e-4 and err_stamps > 5 * err_clock, (err_clock, err_stamps)


def test_filled_samples_are_marked() -> None:
    stamps, y, v, _ = _samples(0.0, 0.0, (0.2, 0.25))
    res = resample_joint_states(stamps, ['j'], y, v, np.arange(600) * DT, ['j'],
                                ResampleSettings(0.06))
    filled = np.flatnonzero(res.filled)
    assert filled.size >= 49 and 199 <= filled[0] <= 201 and 249 <= filled[-1] <= 251
    stamps, y, v, _ = _samples(0.0, 0.0, None)
    clean = resample_joint_states(stamps, ['j'], y, v, np.arange(600) * DT, ['j'],
                                  ResampleSettings(0.06))
    assert not clean.filled.any()


def test_irregular_stamps_are_used_as_stamped() -> None:
    rng = np.random.default_rng(0)
    stamps = np.cumsum(rng.uniform(0.0002, 0.0018, 800)) - 0.01
    assert driver_clock(stamps, DT) is None
