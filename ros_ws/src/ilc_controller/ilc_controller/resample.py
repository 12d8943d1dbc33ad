"""Resample a trial given as time-stamped joint samples onto the reference's grid.

Pure numpy (no rclpy). Input: what ``/joint_states`` carries on any ROS robot, i.e.
per message a stamp [s], joint names, positions [m or rad], velocities [m/s or
rad/s]; plus the reference's time grid t_n = t_start + n·dt (n = 0..N-1) and its
joint names. Output: positions and velocities at t_n, one row per reference joint
((n_joints, N), each joint resampled on its own), and one
:class:`ResampleReport` of what was found on the way (the stamps are the
messages', one per message for all joints, so gaps and jitter are reported once).
Messages that name their joints in different orders are put in the reference's
order first (:func:`joint_columns`).

Method: linear interpolation between the two samples around t_n (``'linear'``,
the default; error ≤ max|ÿ|·Δt²/8, 1.3e-6 m for 10 m/s² at 1 kHz), or cubic
Hermite interpolation through positions and velocities (``'hermite'``, exact for
cubics; use it only when the velocities are clean). Velocities are always
interpolated linearly.

Rules (each a :class:`ResampleError` naming what is wrong, or a reported count):

- joint names: the message's names must be the reference's, in any order (the
  columns are reordered); a missing or extra name is an error (with
  :func:`joint_columns`, naming the message).
- stamps that go back (t[i] < t[i-1]): error (the first offending index). A bag
  read in receive order or a driver whose clock jumped must not be learned from.
- duplicate stamps (t[i] == t[i-1]): the first sample is kept; counted.
- gaps: a spacing of consecutive stamps above ``max_gap_s`` inside the grid's
  span refuses the trial (error listing the longest gaps); shorter irregular
  spacing (jitter, a missed sample or two) is interpolated and reported as
  jitter statistics and a count of spacings above 1.5·dt.
- a missing head or tail (the samples start after t_0 or end before t_{N-1}): up
  to ``max_gap_s`` the last (first) sample is extrapolated with its velocity (and
  the velocity held) and the length is reported; longer is an error.
- non-finite values, shape mismatches, fewer than 2 samples: error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ['ResampleError', 'ResampleSettings', 'ResampleReport', 'ResampledTrial',
           'resample_joint_states', 'joint_columns', 'driver_clock', 'METHODS', 'STAMP_GRIDS']

METHODS = ('linear', 'hermite')
STAMP_GRIDS = ('auto', 'driver', 'stamps')
#: Longest span of consecutive samples [driver periods] bridged by Hermite through
#: positions and velocities; a longer one is a gap: its grid samples are ``filled``.
SHORT_DROP = 4.5


class ResampleError(ValueError):
    """The samples cannot be put on the reference grid (message says why)."""


@dataclass(frozen=True)
class ResampleSettings:
    """How strict resampling is.

    Attributes:
        max_gap_s: longest allowed spacing of consecutive stamps, and longest
            missing head or tail [s] (default 5 ms = 5 samples at 1 kHz).
        method: 'linear' or 'hermite' (see the module docstring).
        stamp_grid: 'driver': the samples were taken on the driver's regular clock
            and the stamps jitter around it: the clock is estimated from the stamps
            (:func:`driver_clock`) and the samples are placed on it; 'stamps': the
            stamps are the sample times; 'auto': the driver's clock where it explains
            the positions better than the stamps do (Δy ≈ v̄·Δt, least squares).
    """

    max_gap_s: float = 0.005
    method: str = 'linear'
    stamp_grid: str = 'auto'

    def __post_init__(self) -> None:
        if self.stamp_grid not in STAMP_GRIDS:
            raise ValueError(f'stamp_grid must be one of {STAMP_GRIDS}, got {self.stamp_grid!r}')
        if not (isinstance(self.max_gap_s, (int, float)) and math.isfinite(self.max_gap_s)
                and self.max_gap_s > 0.0):
            raise ValueError(f'max_gap_s must be a finite number > 0, got {self.max_gap_s!r}')
        if self.method not in METHODS:
            raise ValueError(f'method must be one of {METHODS}, got {self.method!r}')


@dataclass
class ResampleReport:
    """What the samples looked like [s unless said].

    Attributes:
        samples: samples given; ``duplicates``: dropped for a repeated stamp.
        period_mean_s, period_std_s, period_p50_s, period_p99_s, period_max_s:
            statistics of the stamp spacing inside the grid's span.
        late_spacings: spacings above 1.5·dt (a missed sample or more).
        longest_gap_s: the longest spacing inside the grid's span.
        missing_head_s / missing_tail_s: grid time before the first / after the
            last sample (0 when covered).
    """

    samples: int = 0
    duplicates: int = 0
    period_mean_s: float = 0.0
    period_std_s: float = 0.0
    period_p50_s: float = 0.0
    period_p99_s: float = 0.0
    period_max_s: float = 0.0
    late_spacings: int = 0
    longest_gap_s: float = 0.0
    missing_head_s: float = 0.0
    missing_tail_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    def describe(self) -> str:
        """One line for logs and status messages."""
        return (f'{self.samples} samples, {self.duplicates} duplicate stamps, spacing mean '
                f'{self.period_mean_s * 1e3:.3f} ms std {self.period_std_s * 1e3:.3f} ms p99 '
                f'{self.period_p99_s * 1e3:.3f} ms max {self.period_max_s * 1e3:.3f} ms, '
                f'{self.late_spacings} spacings > 1.5 dt, missing head '
                f'{self.missing_head_s * 1e3:.3f} ms tail {self.missing_tail_s * 1e3:.3f} ms')


@dataclass(frozen=True)
class ResampledTrial:
    """Samples on the grid: t [s] (N), position and velocity (n_joints, N), row j =
    reference joint ``names[j]``; ``report`` says how they were found; ``filled``: the
    grid samples between two samples more than ``SHORT_DROP`` driver periods apart (a
    gap: interpolated, not measured), or outside the samples.
    """

    t: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    report: ResampleReport
    filled: np.ndarray | None = None   # (N,) bool: interpolated across missing samples


def _column_order(sample_names: Sequence[str], ref_names: Sequence[str]) -> list[int]:
    sample_names, ref_names = list(sample_names), list(ref_names)
    if len(set(sample_names)) != len(sample_names):
        raise ResampleError(f'joint names repeat in the samples: {sample_names}')
    missing = [n for n in ref_names if n not in sample_names]
    extra = [n for n in sample_names if n not in ref_names]
    if missing or extra:
        raise ResampleError(
            f'joint names {sample_names} do not match the reference {ref_names}'
            + (f': missing {missing}' if missing else '')
            + (f', unexpected {extra}' if extra else ''))
    return [sample_names.index(n) for n in ref_names]


def joint_columns(message_names: Sequence[Sequence[str]], positions: Sequence[Sequence[float]],
                  velocities: Sequence[Sequence[float]], reference_names: Sequence[str]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per-message joint values in the reference's joint order: message i names
    its joints ``message_names[i]`` (any order) with one position and one velocity
    each. Returns (positions, velocities), each (M, J) in ``reference_names`` order.

    Raises:
        ResampleError: naming the message whose names are not the reference's (a
            joint missing or extra), or whose values do not match its names.
    """
    ref = tuple(reference_names)
    j = len(ref)
    pos = np.empty((len(message_names), j))
    vel = np.empty((len(message_names), j))
    order: list[int] = list(range(j))
    last: tuple[str, ...] = ref
    for i, names in enumerate(message_names):
        names = tuple(names)
        if names != last:   # most messages name their joints as the one before
            try:
                order = _column_order(names, ref)
            except ResampleError as exc:
                raise ResampleError(f'message {i}: {exc}') from None
            last = names
        if len(positions[i]) != j or len(velocities[i]) != j:
            raise ResampleError(f'message {i} has {len(positions[i])} positions and '
                                f'{len(velocities[i])} velocities for {j} joints {list(names)}')
        pos[i] = [positions[i][c] for c in order]
        vel[i] = [velocities[i][c] for c in order]
    return pos, vel


def _as_2d(name: str, values: np.ndarray, rows: int, cols: int) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim == 1 and cols == 1:
        a = a.reshape(-1, 1)
    if a.shape != (rows, cols):
        raise ResampleError(f'{name} must have shape ({rows}, {cols}) (samples × joints), '
                            f'got {a.shape}')
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        i, j = (int(x) for x in bad[0])
        raise ResampleError(f'{name} of sample {i}, joint {j} is {float(a[i, j])!r} (not finite)')
    return a


def resample_joint_states(stamps_s: np.ndarray, names: Sequence[str], position: np.ndarray,
                          velocity: np.ndarray, grid_t_s: np.ndarray,
                          reference_names: Sequence[str],
                          settings: ResampleSettings = ResampleSettings()) -> ResampledTrial:
    """Put time-stamped joint samples on the reference grid.

    Args:
        stamps_s: sample stamps [s] (M), in the order received; any epoch, the
            same as ``grid_t_s``'s.
        names: joint names of the samples' columns (J) (messages that name them
            in other orders: :func:`joint_columns` first).
        position, velocity: (M, J) arrays (or (M,) for one joint) [m, m/s or rad, rad/s].
        grid_t_s: the reference's sample times [s] (N, increasing, uniform).
        reference_names: the reference's joint names (J), the output's column order.
        settings: maximum gap and method.

    Raises:
        ResampleError: see the module docstring.
    """
    t = np.asarray(stamps_s, dtype=float).ravel()
    grid = np.asarray(grid_t_s, dtype=float).ravel()
    order = _column_order(names, reference_names)
    pos = _as_2d('position', position, t.size, len(order))[:, order]
    vel = _as_2d('velocity', velocity, t.size, len(order))[:, order]
    _check_stamps(t, grid)
    dt = float(grid[1] - grid[0])
    keep = np.ones(t.size, dtype=bool)
    keep[1:] = np.diff(t) > 0.0
    report = ResampleReport(samples=t.size, duplicates=int(t.size - keep.sum()))
    t, pos, vel = t[keep], pos[keep], vel[keep]
    if t.size < 2:
        raise ResampleError('fewer than 2 distinct stamps: cannot resample')
    t, period = _sample_clock(t, dt, pos, vel, settings.stamp_grid, report)
    _check_ends(t, grid, settings.max_gap_s, report)
    _check_spacing(t, grid, dt, settings.max_gap_s, report)
    out_pos, out_vel, filled = _on_grid(t, pos, vel, grid, period, settings.method)
    if grid[0] < t[0]:
        report.notes.append(f'head extrapolated over {report.missing_head_s:.6f} s')
    if grid[-1] > t[-1]:
        report.notes.append(f'tail extrapolated over {report.missing_tail_s:.6f} s')
    return ResampledTrial(grid.copy(), tuple(reference_names), out_pos, out_vel, report, filled)


def _check_stamps(t: np.ndarray, grid: np.ndarray) -> None:
    """ResampleError: a grid of < 2 times, a non-finite stamp, < 2 samples, a step back."""
    m = t.size
    if grid.size < 2:
        raise ResampleError(f'the reference grid needs >= 2 times, got {grid.size}')
    if not np.all(np.isfinite(t)):
        raise ResampleError(f'stamp {int(np.flatnonzero(~np.isfinite(t))[0])} is not finite')
    if m < 2:
        raise ResampleError(f'{m} samples: at least 2 are needed to resample')
    back = np.flatnonzero(np.diff(t) < 0.0)
    if back.size:
        i = int(back[0]) + 1
        raise ResampleError(
            f'stamps are not monotonic: sample {i} at {t[i]:.9f} s is {t[i - 1] - t[i]:.6f} s '
            f'before sample {i - 1} ({back.size} such step(s) back); nothing learned')


def _sample_clock(t: np.ndarray, dt: float, pos: np.ndarray, vel: np.ndarray,
                  stamp_grid: str, report: ResampleReport) -> tuple[np.ndarray, float]:
    """The samples' times [s] and period [s]: the driver's clock behind the stamps
    (:func:`driver_clock`) or the stamps themselves (``stamp_grid``, noted in ``report``).
    """
    if stamp_grid == 'stamps':
        return t, dt
    clock = driver_clock(t, dt)
    if clock is not None and stamp_grid == 'auto' and not _clock_explains(
            t, clock[0], pos, vel):
        clock = None
    if clock is None:
        report.notes.append('samples placed at their stamps')
        return t, dt
    report.notes.append(f'driver clock {clock[1] * 1e3:.6f} ms from the stamps')
    return clock


def _check_ends(t: np.ndarray, grid: np.ndarray, max_gap_s: float,
                report: ResampleReport) -> None:
    """Missing head and tail [s] into ``report``; ResampleError: one > ``max_gap_s``."""
    report.missing_head_s = max(0.0, float(t[0] - grid[0]))
    report.missing_tail_s = max(0.0, float(grid[-1] - t[-1]))
    for what, length in (('head', report.missing_head_s), ('tail', report.missing_tail_s)):
        if length > max_gap_s:
            raise ResampleError(
                f'missing {what}: the samples {"start" if what == "head" else "end"} '
                f'{length:.6f} s {"after the first" if what == "head" else "before the last"} '
                f'reference time (max {max_gap_s} s); {t.size} samples cover '
                f'{t[0] - grid[0]:+.6f} .. {t[-1] - grid[0]:+.6f} s of a '
                f'{grid[-1] - grid[0]:.6f} s reference')


def _check_spacing(t: np.ndarray, grid: np.ndarray, dt: float, max_gap_s: float,
                   report: ResampleReport) -> None:
    """Spacings bracketing the grid into ``report``; ResampleError: a gap > max_gap_s."""
    lo = max(0, int(np.searchsorted(t, grid[0], side='right')) - 1)
    hi = min(t.size - 1, int(np.searchsorted(t, grid[-1], side='left')))
    spacing = np.diff(t[lo:hi + 1])
    if not spacing.size:
        return
    report.period_mean_s = float(spacing.mean())
    report.period_std_s = float(spacing.std())
    report.period_p50_s = float(np.percentile(spacing, 50))
    report.period_p99_s = float(np.percentile(spacing, 99))
    report.period_max_s = report.longest_gap_s = float(spacing.max())
    report.late_spacings = int(np.count_nonzero(spacing > 1.5 * dt))
    big = np.flatnonzero(spacing > max_gap_s)
    if big.size:
        worst = big[np.argsort(spacing[big])[::-1][:3]]
        listing = ', '.join(f'{spacing[i]:.6f} s at {t[lo + i] - grid[0]:+.6f} s'
                            for i in worst.tolist())
        raise ResampleError(f'{big.size} gap(s) longer than max_gap_s = '
                            f'{max_gap_s} s in the samples: {listing}; trial refused')


def _on_grid(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, grid: np.ndarray,
             period: float, method: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and velocities (J, N) on ``grid``, and the grid points filled rather
    than measured.

    Across a few dropped samples (2..SHORT_DROP periods) positions are bridged by cubic
    Hermite through the two samples' positions and velocities; longer spans are filled
    (``filled``), not measured; a short missing head / tail is extrapolated with the
    edge sample's velocity.
    """
    j = pos.shape[1]
    out_pos = np.empty((j, grid.size))
    out_vel = np.empty((j, grid.size))
    head = grid < t[0]
    tail = grid > t[-1]
    before = np.clip(np.searchsorted(t, grid, side='right') - 1, 0, t.size - 2)
    span = t[before + 1] - t[before]
    bridged = (span > 1.5 * period) & (span <= SHORT_DROP * period)
    for c in range(j):   # each joint on its own
        out_vel[c] = np.interp(grid, t, vel[:, c])
        if method == 'linear':
            out_pos[c] = np.interp(grid, t, pos[:, c])
            if bridged.any():
                out_pos[c, bridged] = _hermite(grid[bridged], t, pos[:, c], vel[:, c])
        else:
            out_pos[c] = _hermite(grid, t, pos[:, c], vel[:, c])
        out_pos[c, head] = pos[0, c] + (grid[head] - t[0]) * vel[0, c]
        out_pos[c, tail] = pos[-1, c] + (grid[tail] - t[-1]) * vel[-1, c]
    filled = head | tail
    wide = np.flatnonzero(np.diff(t) > SHORT_DROP * period)
    if wide.size:
        inside = np.searchsorted(t, grid, side='right') - 1     # the sample before t_n
        filled |= np.isin(inside, wide) & (grid > t[np.clip(inside, 0, t.size - 1)])
    return out_pos, out_vel, filled


def _clock_explains(t: np.ndarray, clock: np.ndarray, pos: np.ndarray,
                    vel: np.ndarray) -> bool:
    """The positions' steps fit the mean velocity times the clock's spacing better
    than times the stamps' (sum of squares over the joints; a tie keeps the stamps).
    """
    dy = np.diff(pos, axis=0)
    vm = 0.5 * (vel[1:] + vel[:-1])
    on_stamps = float(np.sum((dy - vm * np.diff(t)[:, None]) ** 2))
    on_clock = float(np.sum((dy - vm * np.diff(clock)[:, None]) ** 2))
    return on_clock < on_stamps


def driver_clock(t: np.ndarray, dt: float) -> tuple[np.ndarray, float] | None:
    """The driver's regular sample clock behind jittered stamps ``t`` [s] (increasing):
    index steps round((t_m − t_m−1)/T) with T the median spacing (a dropped sample is a
    step of 2; the jitter must stay below T/4), then t ≈ a + b·i by least squares;
    returns (a + b·i_m, b).
    None when a stamp is T/3 or more off that clock (no regular clock: use the stamps)
    or the period is not within a factor 2 of ``dt``.
    """
    spacing = np.diff(t)
    period = float(np.median(spacing))
    if not 0.5 * dt <= period <= 2.0 * dt:
        return None
    # index steps from consecutive spacings (a drop is a step of 2): no drift
    steps = np.round(spacing / period)
    if np.any(steps < 1):
        return None
    idx = np.concatenate([[0.0], np.cumsum(steps)])
    b, a = np.polyfit(idx, t, 1)
    period = float(b)
    fit = a + period * idx
    if float(np.max(np.abs(t - fit))) >= period / 3.0:
        return None
    return fit, period


def _hermite(x: np.ndarray, t: np.ndarray, y: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cubic Hermite through (t, y, dy/dt = v), evaluated at x (held outside)."""
    i = np.clip(np.searchsorted(t, x, side='right') - 1, 0, t.size - 2)
    h = t[i + 1] - t[i]
    s = np.clip((x - t[i]) / h, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return h00 * y[i] + h10 * h * v[i] + h01 * y[i + 1] + h11 * h * v[i + 1]
