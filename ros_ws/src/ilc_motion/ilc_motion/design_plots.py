"""The analysis' figures: the learning circle of the PD-type law (Nyquist plane and
gain over frequency, :func:`plot_learning_circle`) and a model-based law's stationary
learning circle with its predicted max|e| per trial (:func:`plot_law`), as PNGs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ilc_controller.convergence import ConvergenceReport

__all__ = ['plot_learning_circle', 'plot_law']


def plot_learning_circle(
    report: ConvergenceReport, path: Path, title: str, measured: Any = None
) -> None:
    """Nyquist plot of the (Q-weighted) learning map against the unit circle centred
    at 1, and |Q||1 − ·| over frequency, as a PNG; ``measured``: (freqs [Hz], map,
    curve) of ``learning_circles.measured_learning_circle``, drawn as points.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.6))
    _nyquist_axes(ax, ax2, report, measured)
    _gain_axes(ax2, report)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _nyquist_axes(ax: Any, ax2: Any, report: ConvergenceReport, measured: Any) -> None:
    """The learning map X in the Nyquist plane against the circle |1 − X| = 1 (the
    measured points also on ``ax2``, the gain over frequency).
    """
    qs = report.sampled_curve / np.maximum(np.abs(1.0 - report.sampled_map), 1e-300)
    qc = report.continuous_curve / np.maximum(np.abs(1.0 - report.continuous_map), 1e-300)
    # zero-phase Q: |1 − X| = |Q||1 − map| with X = 1 − |Q|(1 − map); X = map without Q
    xs = 1.0 - qs * (1.0 - report.sampled_map)
    xc = 1.0 - qc * (1.0 - report.continuous_map)
    q_note = '' if report.q_cutoff_hz == 0 else f' (Q {report.q_cutoff_hz:g} Hz folded in)'
    th = np.linspace(0, 2 * np.pi, 400)
    ax.fill(1 + np.cos(th), np.sin(th), color='tab:green', alpha=0.08)
    ax.plot(
        1 + np.cos(th), np.sin(th), color='tab:green', lw=1.2, label='learning circle |1 − X| = 1'
    )
    ax.plot(xc.real, xc.imag, color='tab:blue', lw=1.6, label=f'continuous  X = Gc·H{q_note}')
    ax.plot(
        xs.real,
        xs.imag,
        color='tab:red',
        lw=1.6,
        label=f'sampled  X = z^{report.lead_samples}·L·P{q_note}, 0 … Nyquist',
    )
    i_s = int(np.argmax(report.sampled_curve))
    i_c = int(np.argmax(report.continuous_curve))
    ax.plot(xs.real[i_s], xs.imag[i_s], 'o', color='tab:red', ms=7)
    ax.annotate(
        f' worst sampled: {report.circle_sampled:.3f}\n at {report.circle_sampled_hz:.4g} Hz',
        (xs.real[i_s], xs.imag[i_s]),
        color='tab:red',
        fontsize=9,
    )
    ax.plot(xc.real[i_c], xc.imag[i_c], 's', color='tab:blue', ms=6)
    ax.annotate(
        f' worst continuous: {report.circle_continuous:.3f}\n'
        f' at {report.circle_continuous_hz:.4g} Hz',
        (xc.real[i_c], xc.imag[i_c]),
        color='tab:blue',
        fontsize=9,
        xytext=(0, -28),
        textcoords='offset points',
    )
    ax.plot([1], [0], '+', color='tab:green', ms=10)
    if measured is not None and measured[0].size:
        fm, mm, cm = measured
        xm = 1.0 - cm / np.maximum(np.abs(1.0 - mm), 1e-300) * (1.0 - mm)
        ax.plot(xm.real, xm.imag, '.', color='k', ms=4, label='measured (coherent) X')
        ax2.semilogx(fm, cm, '.', color='k', ms=4, label='measured |Q|²|1 − L·P̂|')
    _nyquist_frame(ax, np.concatenate([xs, xc]))


def _nyquist_frame(ax: Any, x: np.ndarray) -> None:
    """Limits (the points ``x`` within |X| < 10 and the circle), labels, legend, grid."""
    pts = np.concatenate([x, [0, 2, 1 + 1j, 1 - 1j]])
    pts = pts[np.abs(pts) < 10]
    pad = 0.15
    ax.set_xlim(min(pts.real.min(), 0) - pad, max(pts.real.max(), 2) + pad)
    ax.set_ylim(min(pts.imag.min(), -1) - pad, max(pts.imag.max(), 1) + pad)
    ax.set_aspect('equal', adjustable='box')
    ax.axhline(0, color='0.8', lw=0.8)
    ax.axvline(0, color='0.8', lw=0.8)
    ax.set_xlabel('Re X')
    ax.set_ylabel('Im X')
    ax.set_title('Nyquist plane: convergence where X stays inside the circle')
    ax.legend(loc='lower left', fontsize=8)
    ax.grid(alpha=0.3)


def _gain_axes(ax2: Any, report: ConvergenceReport) -> None:
    """The per-iteration error gain over frequency [Hz], the bound 1 and Nyquist."""
    fs, fc = report.freqs_sampled_hz, report.freqs_continuous_hz
    ax2.semilogx(
        fc[fc > 0],
        report.continuous_curve[fc > 0],
        color='tab:blue',
        label='continuous |Q||1 − Gc·H|',
    )
    ax2.semilogx(
        fs[fs > 0], report.sampled_curve[fs > 0], color='tab:red', label='sampled |Q|²|1 − L·P|'
    )
    ax2.axhline(1.0, color='k', ls='--', lw=1, label='1 (convergence bound)')
    ax2.axvline(fs.max(), color='0.5', ls=':', lw=1, label=f'Nyquist {fs.max():g} Hz')
    ax2.plot(report.circle_sampled_hz, report.circle_sampled, 'o', color='tab:red')
    ax2.set_xlim(1e-2, fc.max())
    ax2.set_ylim(
        0,
        max(
            1.2,
            1.1 * float(np.max(report.sampled_curve)),
            1.1 * float(np.max(report.continuous_curve)),
        ),
    )
    ax2.set_xlabel('frequency [Hz]')
    ax2.set_ylabel('per-iteration error gain')
    ax2.set_title(
        f'verdict: {report.verdict}'
        + (' + transient growth' if report.transient_growth else '')
        + f'\nlifted N = {report.n_lift}: ρ = {report.rho:.3f}, σ_max = {report.sigma_max:.3f}'
    )
    ax2.legend(loc='upper left', fontsize=8)
    ax2.grid(alpha=0.3, which='both')


def plot_law(
    name: str, freq: Any, peaks: list[float], path: Path, measured: bool = False
) -> None:
    """The stationary learning circle (design and true model, when LTI; ``measured``:
    the true one is a measured response, drawn at its coherent frequencies) and the
    predicted max|e| per trial of a model-based law, as a PNG.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    ax = axes[0]
    if freq is not None:
        f, lam_d, lam_t = freq
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(1 + np.cos(th), np.sin(th), color='tab:green', label='|1 − X| = 1')
        ax.plot((1 - lam_d).real, (1 - lam_d).imag, color='tab:blue', label='X = 1 − λ, design')
        ax.plot(
            (1 - lam_t).real,
            (1 - lam_t).imag,
            '.' if measured else '-',
            color='tab:red',
            label='X = 1 − λ, measured (coherent)' if measured else 'X = 1 − λ, true',
        )
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_title('learning circle (stationary): inside = converging')
        ax.legend(fontsize=8)
    else:
        ax.text(
            0.5,
            0.5,
            'LTV design model:\nno stationary learning circle',
            ha='center',
            va='center',
            transform=ax.transAxes,
        )
    ax.grid(alpha=0.3)
    ax = axes[1]
    if peaks:
        ax.semilogy(range(len(peaks)), peaks, 'o-')
    ax.set_xlabel('trial')
    ax.set_ylabel('max |e| [m]')
    ax.set_title(f'{name}: predicted on the numpy closed loop')
    ax.grid(alpha=0.3, which='both')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
