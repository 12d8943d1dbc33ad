#!/usr/bin/env python3
r"""Estimate the closed loop's frequency response from two trial bags.

    scripts/ros_env.sh python scripts/estimate_frequency_response.py BAG_k BAG_k+1 \
        --out FRF.npz [--segment-samples N] [--joint J] [--min-coherence 0.9] [--plot P.png]

BAG_k and BAG_k+1 are two trial bags of one run (``runs/<run>/bags/trial_<k>``), the same
reference, PD or ILC trials (not LFFC: the LFFC adapts its feed-forward with the PD
output within the trial). Their ``ilc/trial_data`` give δu = u_ff,k+1 − u_ff,k and
δe = e_k+1 − e_k = −P δu; :mod:`ilc_model.frequency_response` estimates P (Welch
H1) and its coherence, and writes FRF.npz, which ``analyze_convergence.py
--true-model-file FRF.npz`` checks a design against (the learning circle where the
coherence is >= ``--min-coherence``). A dedicated excitation trial (u_ff,k+1 = u_ff,k + a
multisine) gives the most accurate response; two ILC iterations a rougher one (see the
module).

Output: FRF.npz (numpy, no pickle): the frequencies [Hz], the complex response P̂ [m/A],
the coherence γ² and the number of averages; a summary line on stdout; with --plot a PNG
of |P̂|, its phase and γ².

Exit codes: 0 written, 1 bad input (the message says what), 2 bad arguments.

Example: scripts/ros_env.sh python scripts/estimate_frequency_response.py
    runs/<run>/bags/trial_0002 runs/<run>/bags/trial_0003 --out frf.npz --plot frf.png
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ilc_motion.bags import BagError


def joint_signals(trial: Any, joint: int) -> dict[str, np.ndarray]:
    """One joint's 1-D signals of a trial's data (``array_codec.Trial``): the one place
    that picks a joint (signals are (N,) for one joint, (n_joints, N) for several).
    """
    out = {}
    for name, values in trial.signals.items():
        a = np.asarray(values, dtype=float)
        if a.ndim == 1:
            if joint != 0:
                raise ValueError(f'the trial has one joint, --joint {joint} asked for')
            out[name] = a
        else:
            if not 0 <= joint < a.shape[0]:
                raise ValueError(f'signal {name} has {a.shape[0]} joints, --joint {joint}')
            out[name] = a[joint]
    return out


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    from ilc_model.frequency_response import COHERENCE_THRESHOLD
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                epilog=__doc__.split('\n\n', 2)[2],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag_k', type=Path, help='trial bag k')
    p.add_argument('bag_k1', type=Path, help='trial bag k+1 (same reference)')
    p.add_argument('--out', type=Path, required=True, help='the frequency response (.npz)')
    p.add_argument('--segment-samples', type=int, default=None,
                   help='samples per Welch segment (default N/8: 15 averages)')
    p.add_argument('--joint', type=int, default=0, help='joint index (default 0)')
    p.add_argument('--min-coherence', type=float, default=COHERENCE_THRESHOLD,
                   help=f'coherence the summary counts as usable (default '
                   f'{COHERENCE_THRESHOLD:g})')
    p.add_argument('--plot', type=Path, default=None, help='Bode plot with coherence (PNG)')
    return p.parse_args(argv)


def estimate(bag_k: Path, bag_k1: Path, segment_samples: int | None = None,
             joint: int = 0) -> Any:
    """The FrequencyResponse of the two bags (ValueError / BagError for bad input)."""
    from ilc_model.frequency_response import estimate_from_trials
    from ilc_motion.bags import read_trial
    from ilc_motion_common.array_codec import PHASE_LFFC
    trials = [read_trial(bag_k), read_trial(bag_k1)]
    for path, trial in zip((bag_k, bag_k1), trials):
        if trial.phase == PHASE_LFFC:
            raise ValueError(f'{path}: trial {trial.trial} is an LFFC trial: its feed-forward '
                             'adapts with the PD output during the trial; use PD or ILC '
                             'trials')
    a, b = trials
    if abs(a.dt_s - b.dt_s) > 1e-9 * a.dt_s:
        raise ValueError(f'the trials have different sample times ({a.dt_s} s, {b.dt_s} s)')
    return estimate_from_trials(
        joint_signals(a, joint), joint_signals(b, joint), a.dt_s, segment_samples,
        name=f'frequency response of trials {a.trial} -> {b.trial} (joint {joint})')


def plot(frf: Any, path: Path, threshold: float) -> None:
    """|P̂|, its phase and the coherence over frequency (coherent points marked)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    f = frf.freqs_hz[1:]
    h, c = frf.response[1:], frf.coherence[1:]
    good = c >= threshold
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    axes[0].loglog(f, np.abs(h), color='0.6', lw=0.8)
    axes[0].loglog(f[good], np.abs(h[good]), '.', color='tab:blue', ms=3)
    axes[0].set_ylabel('|P̂| [m/A]')
    axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(h))), color='0.6', lw=0.8)
    axes[1].set_ylabel('phase [deg]')
    axes[2].semilogx(f, c, color='tab:green')
    axes[2].axhline(threshold, color='k', ls='--', lw=0.8)
    axes[2].set_ylabel('coherence γ²')
    axes[2].set_xlabel('frequency [Hz]')
    for ax in axes:
        ax.grid(alpha=0.3, which='both')
    axes[0].set_title(frf.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    try:
        frf = estimate(args.bag_k, args.bag_k1, args.segment_samples, args.joint)
    except (BagError, ValueError) as exc:
        print(f'estimate_frequency_response: error: {exc}', file=sys.stderr)
        return 1
    frf.save(args.out)
    good = frf.reliable(args.min_coherence)
    band = (f'{frf.freqs_hz[good].min():.3g} .. {frf.freqs_hz[good].max():.3g} Hz'
            if good.any() else 'none')
    print(f'{frf.name}: {frf.freqs_hz.size} frequencies to {frf.freqs_hz[-1]:g} Hz, '
          f'{frf.segments} averages; coherence >= {args.min_coherence:g} at {int(good.sum())} '
          f'of them ({band}); written to {args.out}')
    if args.plot is not None:
        plot(frf, args.plot, args.min_coherence)
        print(f'plot written to {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
