"""Reference profiles: exact boundary values, peak values, CSV parsing and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trajectory_server.profiles import (Reference, csv_profile, fade_in, make_reference,
                                        printer_profile, sinusoid_profile,
                                        start_from_rest_problems)


def test_printer_default_layout():
    ref = printer_profile()
    assert ref.n == 10_000 and ref.dt == 1e-3
    np.testing.assert_allclose(ref.t, np.arange(10_000) * 1e-3)
    # dwell first, then 0 -> 0.1 m in 0.2 s, dwell 0.5 s, back, ...
    assert np.all(ref.position[:501] == 0.0)
    assert ref.position[700] == 0.1 and np.all(ref.position[700:1201] == 0.1)
    assert ref.position[1400] == 0.0
    moving = np.flatnonzero(ref.velocity != 0.0)
    assert moving[0] == 501 and moving[-1] == 9799  # 14 moves, the last ends at 9.8 s
    assert ref.position[-1] == 0.0 and ref.velocity[-1] == 0.0
    assert ref.position.min() == 0.0 and ref.position.max() == 0.1


def test_printer_quintic_boundary_values_are_exact():
    ref = printer_profile()
    for start, end, level0, level1 in ((500, 700, 0.0, 0.1), (1200, 1400, 0.1, 0.0),
                                       (9600, 9800, 0.1, 0.0)):
        assert ref.position[start] == level0 and ref.position[end] == level1
        assert ref.velocity[start] == 0.0 and ref.velocity[end] == 0.0
        assert ref.acceleration[start] == 0.0 and ref.acceleration[end] == 0.0


def test_printer_peak_velocity_and_acceleration():
    stroke, move = 0.1, 0.2
    ref = printer_profile(stroke_m=stroke, move_time_s=move)
    np.testing.assert_allclose(ref.velocity.max(), 1.875 * stroke / move, rtol=1e-12)
    np.testing.assert_allclose(ref.velocity.min(), -1.875 * stroke / move, rtol=1e-12)
    assert ref.velocity[600] == pytest.approx(1.875 * stroke / move, rel=1e-12)  # mid-move
    np.testing.assert_allclose(np.abs(ref.acceleration).max(),
                               10 / math.sqrt(3) * stroke / move ** 2, rtol=1e-4)


def test_printer_derivatives_are_consistent():
    ref = printer_profile(duration_s=2.0)
    np.testing.assert_allclose(np.gradient(ref.position, ref.dt), ref.velocity, atol=2e-4)
    # atol: 2 % of the peak
    np.testing.assert_allclose(np.gradient(ref.velocity, ref.dt), ref.acceleration, atol=0.3)


def test_printer_options_and_errors():
    ref = printer_profile(dt=2e-3, duration_s=3.0, stroke_m=-0.05, move_time_s=0.1,
                          dwell_s=0.2, start_m=0.02)
    assert ref.n == 1500
    assert ref.position[0] == 0.02 and ref.position.min() == pytest.approx(-0.03)
    with pytest.raises(ValueError, match='move_time_s'):
        printer_profile(move_time_s=0.2005)
    with pytest.raises(ValueError, match='dwell_s'):
        printer_profile(dwell_s=-0.1)
    with pytest.raises(ValueError, match='dt'):
        printer_profile(dt=0.0)


def test_sinusoid_is_exact():
    ref = sinusoid_profile(1e-3, 2.0, 0.01, 2.0, offset_m=0.05, fade_in_s=0.0)
    w = 2 * math.pi * 2.0
    np.testing.assert_allclose(ref.position, 0.05 + 0.01 * np.sin(w * ref.t), rtol=1e-14)
    np.testing.assert_allclose(ref.velocity, 0.01 * w * np.cos(w * ref.t), rtol=1e-14)
    np.testing.assert_allclose(ref.acceleration, -0.01 * w * w * np.sin(w * ref.t),
                               rtol=1e-12, atol=1e-12)


def test_reference_validation():
    with pytest.raises(ValueError, match='velocity'):
        Reference(1e-3, np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match='sample 1'):
        Reference(1e-3, [0.0, math.nan, 0.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='dt'):
        Reference(-1e-3, np.zeros(3), np.zeros(3), np.zeros(3))
    ref = Reference(1e-3, [0, 1, 2], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError):
        ref.position[0] = 5.0  # read-only


def _write(tmp_path, text, name='ref.csv'):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_all_columns_round_trip(tmp_path):
    ref = printer_profile(duration_s=1.0)
    lines = ['t,position,velocity,acceleration']
    lines += [f'{float(t)!r},{float(p)!r},{float(v)!r},{float(a)!r}' for t, p, v, a in
              zip(ref.t, ref.position, ref.velocity, ref.acceleration)]
    got = csv_profile(_write(tmp_path, '\n'.join(lines) + '\n'), dt=1e-3)
    assert got.dt == 1e-3 and got.n == ref.n
    np.testing.assert_array_equal(got.position, ref.position)
    np.testing.assert_array_equal(got.velocity, ref.velocity)
    np.testing.assert_array_equal(got.acceleration, ref.acceleration)


def test_csv_derives_missing_columns(tmp_path):
    t = np.arange(50) * 0.01
    text = 't,position\n' + ''.join(f'{a:.2f},{float(0.5 * 3.0 * a * a)!r}\n' for a in t)
    ref = csv_profile(_write(tmp_path, text))
    assert ref.dt == pytest.approx(0.01)
    np.testing.assert_allclose(ref.velocity, 3.0 * t, atol=1e-10)  # exact for a parabola
    np.testing.assert_allclose(ref.acceleration, 3.0, atol=1e-8)


def test_csv_skips_comments_and_blank_lines(tmp_path):
    text = '# made by hand\nt,position,velocity\n\n0,0,0\n0.5,1,0\n# mid\n1.0,2,0\n\n'
    ref = csv_profile(_write(tmp_path, text))
    np.testing.assert_array_equal(ref.position, [0, 1, 2])
    np.testing.assert_array_equal(ref.velocity, [0, 0, 0])


@pytest.mark.parametrize('text, message', [
    ('0,0\n0.1,1\n0.2,2\n', 'row 1: header row required'),
    ('t,position\n0,0\n0.1,abc\n0.2,2\n', r'row 3: column .position.: not a number'),
    ('t,position\n0,0\n0.1,nan\n0.2,2\n', 'row 3: .*not finite'),
    ('t,position\n0,0\n0.1,1,5\n0.2,2\n', 'row 3: expected 2 columns'),
    ('t,position\n0,0\n0.1\n0.2,2\n', 'row 3: expected 2 columns'),
    ('t,position\n0,0\n0.2,1\n0.1,2\n0.3,3\n', 'row 4: time is not increasing'),
    ('t,position\n0,0\n0.1,1\n0.1,2\n0.3,3\n', 'row 4: time is not increasing'),
    ('t,position\n0,0\n0.1,1\n0.2,2\n0.35,3\n0.4,4\n', 'row 5: non-uniform time step'),
    ('t,position\n0.1,0\n0.2,1\n0.3,2\n', 'row 2: time must start at 0'),
    ('t,position\n0,0\n0.1,1\n', 'at least 3 data rows'),
    ('', 'empty'),
    ('t\n0\n', 'header must name 2 to 4 columns'),
])
def test_csv_errors(tmp_path, text, message):
    with pytest.raises(ValueError, match=message):
        csv_profile(_write(tmp_path, text))


def test_csv_dt_mismatch_and_missing_file(tmp_path):
    path = _write(tmp_path, 't,position\n0,0\n0.002,1\n0.004,2\n')
    assert csv_profile(path, dt=2e-3).n == 3
    with pytest.raises(ValueError, match='does not match dt'):
        csv_profile(path, dt=1e-3)
    with pytest.raises(ValueError, match='cannot open'):
        csv_profile(tmp_path / 'missing.csv')


def test_make_reference(tmp_path):
    ref = make_reference('printer', duration_s=2.0)
    assert ref.n == 2000
    assert make_reference('sinusoid', dt=1e-3, duration_s=1.0, amplitude_m=0.01,
                          frequency_hz=1.0).n == 1000
    path = _write(tmp_path, 't,position\n0,0\n0.001,1e-6\n0.002,2e-6\n')
    assert make_reference('csv', path=path).n == 3
    with pytest.raises(ValueError, match='unknown profile'):
        make_reference('zigzag')
    with pytest.raises(ValueError, match='printer'):
        make_reference('printer', bogus=1)


# ------------------------------------------------------------ start from rest
def _fd(x: np.ndarray, dt: float) -> np.ndarray:
    return np.gradient(x, dt, edge_order=2)


@pytest.mark.parametrize('fade', [0.25, 0.5, 0.3337])
def test_sinusoid_fade_in_starts_at_rest_and_joins_smoothly(fade):
    dt = 1e-3
    raw = sinusoid_profile(dt, 2.0, 0.05, 2.0, offset_m=0.02, fade_in_s=0.0)
    ref = sinusoid_profile(dt, 2.0, 0.05, 2.0, offset_m=0.02, fade_in_s=fade)
    assert raw.velocity[0] == pytest.approx(2 * math.pi * 2.0 * 0.05)  # 0.63 m/s
    # boundary values: at rest at the start position
    assert ref.position[0] == 0.02 and ref.velocity[0] == 0.0 and ref.acceleration[0] == 0.0
    assert start_from_rest_problems(ref.position[0], ref.velocity[0], ref.acceleration[0],
                                    0.02) == []
    # after the window: the sinusoid itself, bit for bit
    after = ref.t >= fade
    np.testing.assert_array_equal(ref.position[after], raw.position[after])
    np.testing.assert_array_equal(ref.velocity[after], raw.velocity[after])
    np.testing.assert_array_equal(ref.acceleration[after], raw.acceleration[after])
    # derivatives are the exact ones (against finite differences) and continuous (C2):
    # no jump at the join, sample-to-sample changes of the order of the smooth ones
    np.testing.assert_allclose(ref.velocity[1:-1], _fd(ref.position, dt)[1:-1], atol=2e-4)
    np.testing.assert_allclose(ref.acceleration[1:-1], _fd(ref.velocity, dt)[1:-1], atol=2e-2)
    # no jump anywhere (mean-value bound with the exact derivative) and at the join
    assert np.abs(np.diff(ref.position)).max() <= np.abs(ref.velocity).max() * dt * 1.01
    assert np.abs(np.diff(ref.velocity)).max() <= np.abs(ref.acceleration).max() * dt * 1.01
    m = int(np.count_nonzero(~after))
    jerk_raw = 0.05 * (2 * math.pi * 2.0) ** 3  # A ω³
    assert abs(ref.acceleration[m] - ref.acceleration[m - 1]) <= 2 * jerk_raw * dt
    # the window is monotone 0 -> 1: the faded position stays between r(0) and r
    inside = ~after
    d_raw = raw.position[inside] - 0.02
    d_ref = ref.position[inside] - 0.02
    assert np.all(np.abs(d_ref) <= np.abs(d_raw) + 1e-15)


def test_fade_in_of_a_reference_at_rest_is_the_identity_and_zero_is_off():
    ref = printer_profile()  # at rest for its first 0.5 s dwell
    faded = fade_in(ref, 0.5)
    for name in ('position', 'velocity', 'acceleration'):
        np.testing.assert_array_equal(getattr(faded, name), getattr(ref, name))
    assert fade_in(ref, 0.0) is ref


def test_printer_profile_is_unchanged():
    """The default reference (it starts at rest by itself): figures of the current profile."""
    ref = printer_profile()
    assert ref.n == 10000
    assert ref.position[0] == 0.0 and ref.velocity[0] == 0.0 and ref.acceleration[0] == 0.0
    assert float(ref.position.sum()) == 490.0  # 4900 samples at 0.1 m (and 14 moves)
    assert float(np.abs(ref.acceleration).sum()) == pytest.approx(26247.375, rel=1e-12)
    assert start_from_rest_problems(ref.position[0], ref.velocity[0], ref.acceleration[0],
                                    0.0) == []


def test_bad_fade_in_is_refused():
    with pytest.raises(ValueError, match='fade_in_s must be >= 0'):
        sinusoid_profile(1e-3, 1.0, 0.01, 1.0, fade_in_s=-0.1)
    with pytest.raises(ValueError, match='fade_in_s .* longer than the reference'):
        sinusoid_profile(1e-3, 0.2, 0.01, 1.0, fade_in_s=0.5)
    with pytest.raises(ValueError, match='fade_in_s must be finite'):
        sinusoid_profile(1e-3, 1.0, 0.01, 1.0, fade_in_s=math.nan)


def test_start_away_from_rest_is_reported():
    raw = sinusoid_profile(1e-3, 1.0, 0.05, 2.0, fade_in_s=0.0)
    problems = start_from_rest_problems(raw.position[0], raw.velocity[0], raw.acceleration[0],
                                        0.0)
    assert len(problems) == 1 and 'ṙ(0) = 0.628319 m/s' in problems[0]
    problems = start_from_rest_problems(0.1, 0.0, 2.0, 0.0)
    assert len(problems) == 2
    assert "r(0) = 0.1 m differs from the plant's initial position 0 m" in problems[0]
    assert 'r̈(0) = 2 m/s²' in problems[1]
    assert start_from_rest_problems(0.1, 0.0, 0.0, None) == []  # position not checked
    assert start_from_rest_problems(5e-7, 5e-7, 5e-4, 0.0) == []  # within the tolerances


def test_csv_reference_away_from_rest_is_reported(tmp_path):
    path = tmp_path / 'ramp.csv'
    t = np.arange(100) * 1e-3
    path.write_text('t,position\n' + ''.join(f'{a!r},{0.01 + 0.1 * a!r}\n' for a in t.tolist()))
    ref = csv_profile(path, 1e-3)
    problems = start_from_rest_problems(ref.position[0], ref.velocity[0], ref.acceleration[0],
                                        0.0)
    assert len(problems) == 2 and 'r(0) = 0.01 m' in problems[0] and 'ṙ(0) = 0.1 m/s' in problems[1]
