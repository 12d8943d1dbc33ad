"""The report's figures, the counterparts of the paper's Figs 6-9.

Each is a function ``figure(plt, run, ..., out)`` that writes one PNG:

- :func:`tracking_figure`: r and y vs t, e vs t (Figs 6 and 7), currents if recorded;
- :func:`lffc_parameter_figure`: the LFFC parameters during a trial (Fig. 7b);
- :func:`ilc_figure`: last ILC iteration's y over r, and ε = Σ|r − y| per iteration (Fig. 8);
- :func:`last_error_figure`: last iteration's e vs t, disturbance marked (Fig. 9);
- :func:`learning_curve`: max|e| and RMS per iteration (log scale).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .report_data import PAPER, PARAM_UNITS, RunData, TrialResult, node_param, sci

__all__ = ['pyplot', 'tracking_figure', 'lffc_parameter_figure', 'ilc_figure',
           'last_error_figure', 'learning_curve', 'ideal_lffc']

#: Marker colour of each phase in the figures (EXCITATION: the model-free law's extra
#: trials, which the ILC figures and figures of merit leave out).
PHASE_COLORS = {'pd': 'tab:red', 'lffc': 'tab:orange', 'ilc': 'tab:blue',
                'excitation': 'tab:olive'}
#: Marker of each phase ('o' unless given).
PHASE_MARKERS = {'excitation': 'x'}


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, with the report's style."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    plt.rcParams.update({'figure.dpi': 110, 'axes.grid': True, 'grid.alpha': 0.35,
                         'font.size': 9, 'legend.fontsize': 8})
    return plt


def _disturbance_line(ax: Any, run: RunData, t: np.ndarray) -> None:
    """Dashed line at the disturbance start, if it falls inside the trial."""
    ts = run.disturbance_start_s
    if t.size and t[0] <= ts <= t[-1]:
        ax.axvline(ts, color='tab:purple', ls='--', lw=1.0,
                   label=f'disturbance start t = {ts:g} s')


def _bound_lines(ax: Any, bound: float | None, e: np.ndarray) -> None:
    """±bound [m] lines (none for ``None``: a run that is not the paper's); when the
    error is far below the bound (< 20 %) they would flatten it, so the bound is only
    named in the legend (off scale).
    """
    if bound is None:
        return
    peak = float(np.max(np.abs(e))) if e.size else 0.0
    if peak >= 0.2 * bound:
        ax.axhline(bound, color='gray', ls=':', lw=1.0, label=f'paper bound ±{sci(bound)} m')
        ax.axhline(-bound, color='gray', ls=':', lw=1.0)
    else:
        ax.plot([], [], ' ', label=f'paper bound ±{sci(bound)} m (off scale)')


#: Line styles of joints 0, 1, 2, 3 (one joint: the first, as before several joints).
_JOINT_STYLES = ('-', '-.', ':', (0, (5, 1)))


def _joint_color(base: str, j: int) -> str:
    """``base`` for joint 0, then other tab colours for the next joints."""
    others = ('tab:orange', 'tab:green', 'tab:brown', 'tab:pink')
    return base if j == 0 else others[(j - 1) % len(others)]


def tracking_figure(plt: Any, run: RunData, trial: TrialResult, title: str,
                     bound: float | None, out: Path) -> None:
    """r, y vs t; e vs t with the paper's bound; currents if the trial data has them."""
    sig = {name: np.atleast_2d(v) for name, v in (trial.signals or {}).items()}
    currents: list[str] = [s for s in ('u_fb', 'u_lffc', 'u_ff') if s in sig
                and sig[s].shape == trial.e.shape and np.any(sig[s])]
    if [c for c in currents if c != 'u_fb'] and 'u' in sig and sig['u'].shape == trial.e.shape:
        currents.append('u')
    rows = 3 if currents else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.5 * rows + 0.6), sharex=True,
                             layout='constrained')
    ax = axes[0]
    for j, (tag, row) in enumerate(trial.rows()):
        ax.plot(trial.t, trial.r[row], color='k', lw=1.6, ls=_JOINT_STYLES[j % 4],
                label=f'reference r{tag}')
        ax.plot(trial.t, trial.y[row], color=_joint_color('tab:blue', j), lw=1.0, ls='--',
                label=f'output y{tag}')
    ax.set_ylabel('position [m]')
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    fig.suptitle(f'{title} — trial k = {trial.k} ({run.name})')
    ax = axes[1]
    for j, (tag, row) in enumerate(trial.rows()):
        ax.plot(trial.t, trial.e[row], color=_joint_color('tab:red', j), lw=0.9,
                label=f'error e = r − y{tag}')
    _bound_lines(ax, bound, trial.e)
    _disturbance_line(ax, run, trial.t)
    ax.set_ylabel('tracking error [m]')
    ax.ticklabel_format(axis='y', style='sci', scilimits=(-2, 2))
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    if currents:
        ax = axes[2]
        labels = {'u_fb': 'PD output u_fb', 'u_lffc': 'LFFC feed-forward u_lffc',
                  'u_ff': 'ILC feed-forward Δu', 'u': 'total command u'}
        for tag, row in trial.rows():
            for s in currents:
                ax.plot(trial.t, sig[s][row], lw=0.9, label=labels[s] + tag)
        ax.set_ylabel('motor current [A]')
        ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
                  borderaxespad=0.2)
    axes[-1].set_xlabel('time t [s]')
    fig.savefig(out)
    plt.close(fig)


def ideal_lffc(run: RunData, joint: str = '') -> dict[str, Any]:
    """Ideal a_m = m/km, b_m = d/km, c_m = dc/km and d_m = −F_dist/km (a step at the
    disturbance start), from params.yaml slider_sim (``joint``'s ``<joint>.<name>``
    where set; empty if absent).
    """
    def value(name: str) -> Any:
        own = node_param(run.params, 'slider_sim', f'{joint}.{name}') if joint else None
        return own if own is not None else node_param(run.params, 'slider_sim', name)
    p = {name: value(name) for name in
         ('mass_kg', 'motor_constant_n_per_a', 'viscous_friction_ns_per_m',
          'coulomb_friction_n', 'disturbance_force_n')}
    km = p['motor_constant_n_per_a']
    if not isinstance(km, (int, float)) or km <= 0:
        return {}
    out: dict[str, Any] = {}
    for name, key in (('a_m', 'mass_kg'), ('b_m', 'viscous_friction_ns_per_m'),
                      ('c_m', 'coulomb_friction_n')):
        if isinstance(p[key], (int, float)):
            out[name] = float(p[key]) / km
    force = p['disturbance_force_n']
    out['d_m'] = ('step', 0.0, -float(force) / km if isinstance(force, (int, float)) else 0.0)
    return out


def lffc_parameter_figure(plt: Any, run: RunData, trial: TrialResult, out: Path) -> None:
    """Fig. 7b: the learned LFFC parameters during the trial beside their ideal values."""
    lp = trial.lffc
    assert lp is not None
    ideal = ideal_lffc(run, trial.joint_names[0] if trial.joint_names else '')
    n = len(lp.names)
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 1.9 * n + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    t_end = float(trial.t[-1]) if trial.t.size else float(lp.t[-1])
    for i, (ax, name) in enumerate(zip(axes, lp.names)):
        style = '-' if lp.t.size > 20 else 'o-'
        ax.plot(lp.t, lp.values[:, i], style, color='tab:orange', lw=1.2, ms=3,
                label=f'learned {name}')
        target = ideal.get(name)
        if isinstance(target, tuple):
            _, before, after = target
            ts = run.disturbance_start_s
            ax.step([0.0, ts, t_end], [before, after, after], where='post', color='k',
                    ls='--', lw=1.0, label=f'ideal −F_dist/km ({after:.4g} from {ts:g} s)')
        elif target is not None:
            ax.axhline(target, color='k', ls='--', lw=1.0, label=f'ideal {target:.4g}')
        ax.set_ylabel(f'{name} [{PARAM_UNITS.get(name, "?")}]')
        ax.legend(loc='best', framealpha=0.85)
    of_joint = f' of joint {trial.joint_names[0]}' if len(trial.joint_names) > 1 else ''
    axes[0].set_title(f'LFFC parameters{of_joint} during trial k = {trial.k}'
                      + ('' if ideal else ' (no params.yaml: ideal values unknown)'))
    axes[-1].set_xlabel('trial time t [s] (receive time mapped onto state stamps)')
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def ilc_figure(plt: Any, run: RunData, last: TrialResult, out: Path) -> None:
    """Fig. 8: last iteration's y over r; ε = Σ|r − y| per iteration."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.0, 3.8))
    for j, (tag, row) in enumerate(last.rows()):
        ax1.plot(last.t, last.r[row], color='k', lw=1.8, ls=_JOINT_STYLES[j % 4],
                 label=f'reference r{tag}')
        ax1.plot(last.t, last.y[row], color=_joint_color('tab:cyan', j), lw=0.9, ls='--',
                 label=f'output y{tag} (k = {last.k})')
    ax1.set_xlabel('time t [s]')
    ax1.set_ylabel('position [m]')
    ax1.set_title('last ILC iteration: output over reference')
    ax1.legend(loc='center right', framealpha=0.85)
    for phase in PHASE_COLORS:
        ts = run.of_phase(phase)
        if ts:
            ax2.plot([t.k for t in ts], [t.sum_abs_error_m for t in ts],
                     PHASE_MARKERS.get(phase, 'o'),
                     color=PHASE_COLORS[phase], ms=4, label=phase.upper(), zorder=3)
    ax2.plot([t.k for t in run.trials], [t.sum_abs_error_m for t in run.trials], '-',
             color='gray', lw=0.8, zorder=2)
    ax2.set_xlabel('iteration (trial k)')
    ax2.set_ylabel('ε = Σₙ |rₙ − yₙ|  [m]')
    ax2.set_title('error norm per iteration (paper eq. 7)')
    ax2.set_ylim(bottom=0.0)
    ax2.legend(loc='upper right')
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def last_error_figure(plt: Any, run: RunData, last: TrialResult, out: Path) -> None:
    """Fig. 9: the last ILC iteration's e vs t, the disturbance start marked."""
    fig, ax = plt.subplots(figsize=(8.0, 3.6), layout='constrained')
    for j, (tag, row) in enumerate(last.rows()):
        ax.plot(last.t, last.e[row], color=_joint_color('tab:blue', j), lw=0.9,
                label=f'error e = r − y{tag} (k = {last.k})')
    _bound_lines(ax, PAPER['ilc_peak_m'] if run.is_paper else None, last.e)
    _disturbance_line(ax, run, last.t)
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('tracking error [m]')
    ax.ticklabel_format(axis='y', style='sci', scilimits=(-2, 2))
    fig.suptitle(f'last ILC iteration k = {last.k}: max|e| = {last.max_abs_error_m:.2e} m')
    ax.legend(loc='lower right', bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
              borderaxespad=0.2)
    fig.savefig(out)
    plt.close(fig)


def learning_curve(plt: Any, run: RunData, out: Path) -> None:
    """max|e| and RMS e per iteration on a log scale, markers coloured by phase."""
    fig, ax = plt.subplots(figsize=(9.0, 3.8))
    ks = [t.k for t in run.trials]
    ax.semilogy(ks, [t.max_abs_error_m for t in run.trials], '-', color='tab:blue', lw=1.2,
                label='max|e|')
    ax.semilogy(ks, [t.rms_error_m for t in run.trials], '--', color='tab:green', lw=1.2,
                label='RMS e')
    names = run.trials[0].joint_names if run.trials else ()
    if len(names) > 1 and all(len(t.joint_max_abs_error_m) == len(names) for t in run.trials):
        for j, name in enumerate(names):
            ax.semilogy(ks, [t.joint_max_abs_error_m[j] for t in run.trials],
                        _JOINT_STYLES[(j + 1) % 4], color=_joint_color('tab:purple', j), lw=1.0,
                        label=f'max|e| {name}')
    for phase in PHASE_COLORS:
        ts = run.of_phase(phase)
        marker = PHASE_MARKERS.get(phase, 'o')
        if ts:
            ax.semilogy([t.k for t in ts], [t.max_abs_error_m for t in ts], marker, ms=5,
                        color=PHASE_COLORS[phase], label=f'{phase.upper()} trial', zorder=3)
            ax.semilogy([t.k for t in ts], [t.rms_error_m for t in ts], marker, ms=5,
                        color=PHASE_COLORS[phase], zorder=3)
    for name, key, color in (('PD', 'pd_peak_m', 'tab:red'), ('LFFC', 'lffc_peak_m', 'tab:orange'),
                             ('ILC', 'ilc_peak_m', 'tab:blue')) if run.is_paper else ():
        ax.axhline(PAPER[key], color=color, ls=':', lw=1.0,
                   label=f'paper {name} bound {sci(PAPER[key])} m')
    ax.set_xlabel('iteration (trial k)')
    ax.set_ylabel('tracking error [m] (log scale)')
    ax.set_title(f'learning curve — {run.name}')
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
