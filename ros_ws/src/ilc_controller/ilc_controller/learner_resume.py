"""Resuming a :class:`ilc_controller.learner.Learner` (the ``learner`` argument; not
imported here, which would make an import circle) from its trial store (pure numpy).

After trials 0..j are stored: the divergence guard is rebuilt from their max|e| and
the feed-forward each applied (and the recorded unfreeze requests), and a model_free
law whose last stored trial is not an EXCITATION trial re-arms the excitation of
trial j, so that the EXCITATION trial j + 1 is learned from.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ilc_controller.divergence import DivergenceGuard
from ilc_motion_common.array_codec import PHASE_EXCITATION, PHASE_ILC, PHASE_LFFC, PHASE_PD

__all__ = ['replay_guard', 'rearm_excitation', 'rows']


def rows(values: Any, shape: Sequence[int]) -> np.ndarray | None:
    """A stored per-joint array as ``shape`` (n_joints, N) (a one-joint store's 1-D
    arrays included), None if it does not fit.
    """
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1 and shape[0] == 1:
        arr = arr.reshape(1, -1)
    return arr if arr.shape == tuple(shape) else None


def replay_guard(learner: Any, last: int) -> None:
    """Rebuild ``learner.guard`` (and its peaks) from the stored trials 0..last and the
    recorded unfreeze requests.
    """
    store, log = learner.store, learner._log
    assert store is not None
    try:
        requests = store.unfreeze_requests()
    except ValueError as exc:
        log('error', f'unfreeze requests not replayed: {exc}')
        requests = []
    observations = []
    shape = (len(learner.config.joints), learner.n)
    delta_u = np.zeros(shape)
    for j in range(last + 1):
        try:
            data = store.load(j)
        except (ValueError, FileNotFoundError) as exc:
            log('warn', f'divergence guard not rebuilt past trial {j}: {exc}')
            requests = [r for r in requests if r < j]
            break
        e = rows(data.get('e', np.empty(0)), shape)
        applied = rows(data['u_ff'], shape) if 'u_ff' in data else delta_u
        if applied is None:
            applied = delta_u
        # an excitation trial (model_free) is not a trial of the guard
        if e is not None and data.get('phase') != PHASE_EXCITATION:
            learner.peaks[j] = np.max(np.abs(e), axis=1).tolist()
            observations.append((j, float(np.max(np.abs(e))), applied))
        stored = rows(data['next_delta_u'], shape)
        delta_u = stored if stored is not None else np.zeros(shape)
    learner.guard = DivergenceGuard.replay(learner.config.guard, observations, requests)
    if learner.guard.frozen:
        log('warn', f'learning FROZEN (from the stored trials): {learner.guard.reason}; the '
            f'best Δu (trial {learner.guard.best_trial}) is published for every trial')


def rearm_excitation(learner: Any, j: int, stored: np.ndarray) -> bool:
    """Resumed after trial j (model_free): if j is a stored PD / LFFC / ILC trial (not
    EXCITATION; a store without phases: not re-armed) and the guard is not frozen, its
    Δu_{j+1} is the excitation input: compute it again from trial j (the law's pending
    state). Returns True when Δu_{j+1} is that excitation input.
    """
    laws, store, log = learner.laws, learner.store, learner._log
    if laws is None or store is None or not laws.needs_excitation or learner.guard.frozen:
        return False
    try:
        data = store.load(j)
    except (ValueError, FileNotFoundError) as exc:
        log('warn', f'excitation of trial {j} not re-armed: {exc}')
        return False
    if data.get('phase') not in (PHASE_PD, PHASE_LFFC, PHASE_ILC):
        return False
    shape = (len(learner.config.joints), learner.n)
    signals = {name: np.asarray(v) for name, v in data.items()
               if name not in ('next_delta_u', 'trial', 'phase')}
    base = rows(data['u_ff'], shape) if 'u_ff' in data else None
    if base is None:
        log('warn', f'excitation of trial {j} not re-armed: no u_ff stored')
        return False
    try:
        again = laws.excitation_input(base, signals)
    except ValueError as exc:
        log('warn', f'excitation of trial {j} not re-armed: {exc}')
        return False
    if not np.allclose(again, stored, rtol=0.0, atol=1e-12):
        log('warn', f'excitation of trial {j} not re-armed: the stored Δu_{j + 1} is not its '
            'excitation input')
        return False
    learner.excitation_of = (j, base, signals)
    log('info', f'resumed after trial {j}: Δu_{j + 1} is its excitation input (model_free)')
    return True
