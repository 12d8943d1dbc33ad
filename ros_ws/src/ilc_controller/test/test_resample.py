"""Resampling time-stamped joint samples onto the reference grid, against an
analytic signal y = A sin(ωt), v = Aω cos(ωt) (ilc_controller.resample).
"""
from __future__ import annotations

import numpy as np
import pytest

from ilc_controller.resample import (ResampleError, ResampleSettings, joint_columns,
                                     resample_joint_states)

A, W = 0.05, 2 * np.pi * 2.0      # 5 cm at 2 Hz: |ÿ| <= A ω² = 7.9 m/s²
DT = 0.001
GRID = np.arange(2000) * DT


def signal(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return A * np.sin(W * t), A * W * np.cos(W * t)


def stamps_with_jitter(seed: int = 1, jitter_s: float = 2e-4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(-3, 2004) * DT + 0.37e-3 + rng.uniform(-jitter_s, jitter_s, 2007)
    return np.sort(t)


def test_jitter_is_interpolated_within_the_linear_bound_and_reported() -> None:
    t = stamps_with_jitter()
    y, v = signal(t)
    out = resample_joint_states(t, ['x'], y, v, GRID, ['x'])
    ref_y, ref_v = signal(GRID)
    # linear interpolation: |error| <= max|ÿ| h²/8 with h the largest spacing
    h = np.diff(t).max()
    bound = A * W * W * h * h / 8
    assert np.max(np.abs(out.position[0] - ref_y)) <= bound
    assert np.max(np.abs(out.velocity[0] - ref_v)) <= A * W ** 3 * h * h / 8
    r = out.report
    assert r.samples == 2007 and r.duplicates == 0
    assert abs(r.period_mean_s - DT) < 2e-5
    assert 1e-5 < r.period_std_s < 2e-4
    assert r.period_max_s == pytest.approx(h, abs=1e-12) or r.period_max_s <= h
    assert r.missing_head_s == 0.0 and r.missing_tail_s == 0.0


def test_hermite_is_more_accurate_than_linear() -> None:
    t = stamps_with_jitter()
    y, v = signal(t)
    ref_y, _ = signal(GRID)
    lin = resample_joint_states(t, ['x'], y, v, GRID, ['x'])
    her = resample_joint_states(t, ['x'], y, v, GRID, ['x'], ResampleSettings(method='hermite'))
    e_lin = np.max(np.abs(lin.position[0] - ref_y))
    e_her = np.max(np.abs(her.position[0] - ref_y))
    assert e_her < e_lin / 100


def test_short_gaps_are_counted_and_bridged_long_gaps_refuse_the_trial() -> None:
    t = np.arange(-2, 2003) * DT
    drop = (t > 0.5) & (t < 0.5035)          # 3 samples missing: a 4 ms spacing
    t1 = t[~drop]
    y, v = signal(t1)
    out = resample_joint_states(t1, ['x'], y, v, GRID, ['x'])
    assert out.report.late_spacings == 1
    assert out.report.longest_gap_s == pytest.approx(0.004, abs=1e-9)
    assert np.max(np.abs(out.position[0] - signal(GRID)[0])) <= A * W * W * 0.004 ** 2 / 8
    drop = (t > 1.2) & (t < 1.2105)          # 10 samples missing: 11 ms > 5 ms
    t2 = t[~drop]
    y, v = signal(t2)
    with pytest.raises(ResampleError, match=r'1 gap\(s\) longer than max_gap_s = 0.005 s.*0.011'):
        resample_joint_states(t2, ['x'], y, v, GRID, ['x'])
    # the same trial passes with a looser limit
    resample_joint_states(t2, ['x'], y, v, GRID, ['x'], ResampleSettings(max_gap_s=0.02))


def test_missing_tail() -> None:
    t = np.arange(-2, 1997) * DT               # ends 3 ms before the last grid time 1.999 s
    y, v = signal(t)
    out = resample_joint_states(t, ['x'], y, v, GRID, ['x'])
    assert out.report.missing_tail_s == pytest.approx(0.003, abs=1e-9)
    # extrapolated with the last velocity: error <= ÿ·τ²/2
    assert np.max(np.abs(out.position[0, -3:] - signal(GRID[-3:])[0])) <= A * W * W * 0.003 ** 2 / 2
    t = np.arange(-2, 1900) * DT               # 100 ms short
    y, v = signal(t)
    with pytest.raises(ResampleError, match='missing tail: the samples end 0.1000'):
        resample_joint_states(t, ['x'], y, v, GRID, ['x'])


def test_non_monotonic_and_duplicate_stamps() -> None:
    t = np.arange(-2, 2003) * DT
    y, v = signal(t)
    dup_t = np.insert(t, 500, t[499])
    out = resample_joint_states(dup_t, ['x'], np.insert(y, 500, y[499]), np.insert(v, 500, v[499]),
                                GRID, ['x'])
    assert out.report.duplicates == 1
    back = t.copy()
    back[700], back[701] = back[701], back[700]
    with pytest.raises(ResampleError, match='stamps are not monotonic: sample 701'):
        resample_joint_states(back, ['x'], y, v, GRID, ['x'])


def test_joint_names_are_matched_and_reordered() -> None:
    t = np.arange(-2, 2003) * DT
    y, v = signal(t)
    pos = np.column_stack([2 * y, y])
    vel = np.column_stack([2 * v, v])
    out = resample_joint_states(t, ['b', 'a'], pos, vel, GRID, ['a', 'b'])
    np.testing.assert_allclose(out.position[1], 2 * out.position[0], atol=1e-15)
    with pytest.raises(ResampleError, match=r"joint names \['elbow'\] do not match the "
                                            r"reference \['x'\]: missing \['x'\]"):
        resample_joint_states(t, ['elbow'], y, v, GRID, ['x'])


def test_bad_values() -> None:
    t = np.arange(-2, 2003) * DT
    y, v = signal(t)
    y[10] = np.nan
    with pytest.raises(ResampleError, match='position of sample 10, joint 0 is nan'):
        resample_joint_states(t, ['x'], y, v, GRID, ['x'])
    with pytest.raises(ResampleError, match='at least 2'):
        resample_joint_states(t[:1], ['x'], v[:1], v[:1], GRID, ['x'])
    with pytest.raises(ValueError, match='max_gap_s'):
        ResampleSettings(max_gap_s=0.0)


# ---- two joints: x = A sin(ωt) and z = B cos(2ωt) + 0.1, each resampled on its own
B = 0.02


def two(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions, velocities) as (M, 2) samples × joints [x, z]."""
    y, v = signal(t)
    z, w = B * np.cos(2 * W * t) + 0.1, -2 * W * B * np.sin(2 * W * t)
    return np.column_stack([y, z]), np.column_stack([v, w])


def test_two_joints_jitter_gap_and_tail_against_the_analytic_signals() -> None:
    t = stamps_with_jitter(seed=3)
    t = t[~((t > 0.8) & (t < 0.8025))]          # a ~3 ms gap
    t = t[t < 1.997]                              # a ~2-3 ms missing tail
    pos, vel = two(t)
    out = resample_joint_states(t, ['z', 'x'], pos[:, ::-1], vel[:, ::-1], GRID, ['x', 'z'])
    assert out.position.shape == out.velocity.shape == (2, GRID.size)
    exact_pos, exact_vel = two(GRID)
    h = np.diff(t).max()
    body = GRID <= t[-1]
    # linear interpolation bound per joint: max|ÿ_j| h²/8
    for row, accel in ((0, A * W * W), (1, B * 4 * W * W)):
        err = np.abs(out.position[row] - exact_pos[:, row])
        assert np.max(err[body]) <= accel * h * h / 8, row
        # the tail extrapolated with the last velocity: <= ÿ τ²/2
        tau = GRID[-1] - t[-1]
        assert np.max(err[~body]) <= accel * tau * tau / 2 + 1e-15, row
    # one report for the message stamps of both joints
    r = out.report
    assert r.samples == t.size and r.late_spacings >= 1
    assert r.longest_gap_s == pytest.approx(h, abs=1e-12) and 0.0025 < h < 0.0040
    assert r.missing_tail_s == pytest.approx(GRID[-1] - t[-1], abs=1e-12)


def test_two_joints_named_per_message_in_any_order() -> None:
    t = np.arange(-2, 2003) * DT
    pos, vel = two(t)
    names = [('x', 'z') if i % 2 else ('z', 'x') for i in range(t.size)]
    p_msg = [row if i % 2 else row[::-1] for i, row in enumerate(pos.tolist())]
    v_msg = [row if i % 2 else row[::-1] for i, row in enumerate(vel.tolist())]
    p2, v2 = joint_columns(names, p_msg, v_msg, ['x', 'z'])
    np.testing.assert_array_equal(p2, pos)
    np.testing.assert_array_equal(v2, vel)
    out = resample_joint_states(t, ['x', 'z'], p2, v2, GRID, ['x', 'z'])
    np.testing.assert_allclose(out.position.T, two(GRID)[0], atol=1e-15)
    # a joint missing from one message: refused, naming the message and the joint
    names[700] = ('x',)
    p_msg[700] = p_msg[700][:1]
    v_msg[700] = v_msg[700][:1]
    with pytest.raises(ResampleError, match=r"message 700: joint names \['x'\] do not match "
                                            r"the reference \['x', 'z'\]: missing \['z'\]"):
        joint_columns(names, p_msg, v_msg, ['x', 'z'])
    names[700] = ('x', 'z')
    with pytest.raises(ResampleError, match='message 700 has 1 positions and 1 velocities '
                                            'for 2 joints'):
        joint_columns(names, p_msg, v_msg, ['x', 'z'])
