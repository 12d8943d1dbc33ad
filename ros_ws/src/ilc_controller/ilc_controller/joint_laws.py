"""One learning law per joint, decoupled (pure numpy, no rclpy).

Several joints (docs/ARCHITECTURE.md, "Several joints"): the laws of
:mod:`ilc_controller.laws` stay one-joint (1-D signals); the learner applies one law
instance per joint, each on its joint's row of the trial's (n_joints, N) signals
(``t`` (N,) shared), and stacks the results: Δu_{k+1} is (n_joints, N) [A].

A law that needs an excitation trial (``needs_excitation``, model_free) is driven the
same way, joint by joint: :meth:`excitation_input` after trial k, :meth:`set_excitation`
with the excitation trial's data, then :meth:`update` with trial k's Δu and data.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .laws import LearningLaw

__all__ = ['JointLaws']


class JointLaws:
    """The laws of joints ``joint_names`` (one each, in order), applied row by row."""

    def __init__(self, laws: Sequence[LearningLaw], joint_names: Sequence[str]) -> None:
        if not laws or len(laws) != len(joint_names):
            raise ValueError(f'{len(laws)} laws for joints {list(joint_names)}: give one per '
                             'joint')
        self.laws = list(laws)
        self.joint_names = tuple(joint_names)

    @property
    def needs_excitation(self) -> bool:
        """The laws need an excitation trial before each update (model_free)."""
        return any(getattr(law, 'needs_excitation', False) for law in self.laws)

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} (n_joints, N) [A] from the Δu_k applied (n_joints, N) and the trial's
        signals (``t`` (N,), the others (n_joints, N)); law j sees joint j's 1-D rows.
        ValueError (from a law, or for a shape that does not fit) names the joint.
        """
        return self._per_joint('update', trial, delta_u)

    def excitation_input(self, delta_u: np.ndarray,
                         trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """The excitation trial's feed-forward (n_joints, N) [A] after trial k (Δu_k and
        its data, as :meth:`update`); ValueError if a law has no excitation trial.
        """
        if not self.needs_excitation:
            raise ValueError('the learning law needs no excitation trial')
        return self._per_joint('excitation_input', trial, delta_u)

    def set_excitation(self, trial_exc: Mapping[str, np.ndarray]) -> None:
        """The excitation trial's data (its signals as :meth:`update`'s)."""
        if not self.needs_excitation:
            raise ValueError('the learning law needs no excitation trial')
        self._per_joint('set_excitation', trial_exc)

    def _per_joint(self, method: str, trial: Mapping[str, np.ndarray],
                   delta_u: np.ndarray | None = None) -> np.ndarray:
        """``law.<method>([Δu row,] joint signals)`` for every joint, results stacked."""
        nj = len(self.laws)
        du = None
        if delta_u is not None:
            du = np.asarray(delta_u, dtype=np.float64)
            if du.ndim != 2 or du.shape[0] != nj:
                raise ValueError(f'Δu has shape {du.shape}, expected ({nj}, N) for joints '
                                 f'{list(self.joint_names)}')
        rows = []
        for j, (law, joint) in enumerate(zip(self.laws, self.joint_names)):
            signals = {name: np.asarray(v) if np.ndim(v) == 1 else np.asarray(v)[j]
                       for name, v in trial.items()}
            call = getattr(law, method)
            try:
                rows.append(call(signals) if du is None else call(du[j], signals))
            except ValueError as exc:
                raise ValueError(f'joint {joint}: {exc}' if nj > 1 else str(exc)) from None
        return np.empty((0, 0)) if du is None else np.vstack(rows)

    @property
    def limit_active(self) -> bool:
        """The last update of some joint was projected onto the current limit."""
        return any(law.limit_active for law in self.laws)

    @property
    def limited_samples(self) -> int:
        """Samples clipped in the last update, summed over the joints."""
        return sum(int(law.limited_samples) for law in self.laws if law.limit_active)
