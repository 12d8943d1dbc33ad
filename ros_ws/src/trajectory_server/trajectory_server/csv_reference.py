"""Reading a reference from a CSV file with a header row and columns
``t,position[,velocity[,acceleration]]`` (s, m, m/s, m/s²); see
:func:`trajectory_server.profiles.csv_profile`. Pure numpy (no rclpy).
"""
from __future__ import annotations

import csv
import math

import numpy as np

__all__ = ['read_csv_samples']


def read_csv_samples(path: str, dt: float | None) -> tuple[float, np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """(dt [s], position [m], velocity [m/s], acceleration [m/s²]) of the CSV file at
    ``path`` (``dt``: the nominal step it must match, or None). Missing velocity /
    acceleration columns are derived with second-order finite differences. Errors
    are ValueError naming the file and line (row) number.
    """
    header, rows = _read_rows(path)
    if len(rows) < 3:
        raise ValueError(f'{path}: need at least 3 data rows, got {len(rows)}')
    data = np.array([v for _, v in rows])
    spacing = _uniform_spacing(path, data[:, 0], [ln for ln, _ in rows], dt)
    pos = data[:, 1]
    vel = data[:, 2] if data.shape[1] > 2 else np.gradient(pos, spacing, edge_order=2)
    acc = data[:, 3] if data.shape[1] > 3 else np.gradient(vel, spacing, edge_order=2)
    return float(spacing), pos, vel, acc


def _read_rows(path: str) -> tuple[list[str], list[tuple[int, list[float]]]]:
    """The header and the (line number, values) of each data row; blank lines and
    lines starting with ``#`` are skipped.
    """
    rows: list[tuple[int, list[float]]] = []
    header: list[str] | None = None
    try:
        fh = open(path, newline='', encoding='utf-8')
    except OSError as exc:
        raise ValueError(f'{path}: cannot open reference file: {exc.strerror}') from None
    with fh:
        for lineno, fields in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in fields]
            if not cells or all(c == '' for c in cells) or cells[0].startswith('#'):
                continue
            if header is None:
                header = _header(path, lineno, cells)
                continue
            rows.append((lineno, _values(path, lineno, header, cells)))
    if header is None:
        raise ValueError(f'{path}: empty reference file (header row required)')
    return header, rows


def _header(path: str, lineno: int, cells: list[str]) -> list[str]:
    """The header row: 2 to 4 column names, not numbers."""
    try:
        float(cells[0])
    except ValueError:
        pass
    else:
        raise ValueError(f'{path}: row {lineno}: header row required '
                         '(t,position[,velocity[,acceleration]]), got numbers')
    if not 2 <= len(cells) <= 4:
        raise ValueError(f'{path}: row {lineno}: header must name 2 to 4 columns '
                         f'(t,position[,velocity[,acceleration]]), got {len(cells)}')
    return cells


def _values(path: str, lineno: int, header: list[str], cells: list[str]) -> list[float]:
    """A data row's finite numbers, one per header column."""
    if len(cells) != len(header):
        raise ValueError(f'{path}: row {lineno}: expected {len(header)} columns '
                         f'({",".join(header)}), got {len(cells)}')
    values = []
    for col, cell in zip(header, cells):
        try:
            value = float(cell)
        except ValueError:
            raise ValueError(f'{path}: row {lineno}: column {col!r}: '
                             f'not a number: {cell!r}') from None
        if not math.isfinite(value):
            raise ValueError(f'{path}: row {lineno}: column {col!r}: '
                             f'not finite: {cell!r}')
        values.append(value)
    return values


def _uniform_spacing(path: str, t: np.ndarray, lines: list[int], dt: float | None) -> float:
    """The time step [s] of ``t``: from 0, increasing, uniform (relative tolerance 1e-6);
    ``dt`` when given and it matches.
    """
    if abs(t[0]) > 1e-9:
        raise ValueError(f'{path}: row {lines[0]}: time must start at 0, got {float(t[0])!r}')
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(f'{path}: row {lines[k]}: time is not increasing '
                         f'({float(t[k - 1])!r} -> {float(t[k])!r})')
    spacing = (t[-1] - t[0]) / (len(t) - 1)
    tol = 1e-6 * spacing
    bad = np.flatnonzero(np.abs(steps - spacing) > tol)
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(f'{path}: row {lines[k]}: non-uniform time step '
                         f'{float(steps[k - 1])!r} s (expected {float(spacing)!r} s)')
    # the times are uniform; prefer the nominal dt when it matches
    if dt is not None:
        if abs(spacing - dt) > 1e-6 * dt:
            raise ValueError(f'{path}: time step {float(spacing)!r} s does not match dt = {dt!r} s')
        spacing = dt
    return spacing
