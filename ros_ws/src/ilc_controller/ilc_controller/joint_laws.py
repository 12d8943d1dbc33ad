"""One learning law per joint, decoupled (pure numpy, no rclpy).

Several joints (docs/ARCHITECTURE.md, "Several joints"): the laws of
:mod:`ilc_controller.laws` stay one-joint (1-D signals); the learner applies one law
instance per joint, each on its joint's row of the trial's (n_joints, N) signals
(``t`` (N,) shared), and stacks the results: Δu_{k+1} is (n_joints, N) [A].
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

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} (n_joints, N) [A] from the Δu_k applied (n_joints, N) and the trial's
        signals (``t`` (N,), the others (n_joints, N)); law j sees joint j's 1-D rows.
        ValueError (from a law, or for a shape that does not fit) names the joint.
        """
        du = np.asarray(delta_u, dtype=np.float64)
        nj = len(self.laws)
        if du.ndim != 2 or du.shape[0] != nj:
            raise ValueError(f'Δu has shape {du.shape}, expected ({nj}, N) for joints '
                             f'{list(self.joint_names)}')
        rows = []
        for j, (law, joint) in enumerate(zip(self.laws, self.joint_names)):
            signals = {name: np.asarray(v) if np.ndim(v) == 1 else np.asarray(v)[j]
                       for name, v in trial.items()}
            try:
                rows.append(law.update(du[j], signals))
            except ValueError as exc:
                raise ValueError(f'joint {joint}: {exc}' if nj > 1 else str(exc)) from None
        return np.vstack(rows)

    @property
    def limit_active(self) -> bool:
        """The last update of some joint was projected onto the current limit."""
        return any(law.limit_active for law in self.laws)

    @property
    def limited_samples(self) -> int:
        """Samples clipped in the last update, summed over the joints."""
        return sum(int(law.limited_samples) for law in self.laws if law.limit_active)
