"""PD-type law (paper eq. 14-23): the one class of the PD-type ILC.

Δu_{k+1} = Q(Δu_k + L s_k) is ``ilc.pd_type_update`` (the arithmetic, unchanged);
the class picks the learning signal s_k from the trial data and projects the result
onto |Δu| <= current_limit_a (no limit by default, so the output is the same to
the digit).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ..ilc import LEARNING_SIGNALS, ILCSettings, pd_type_update
from .base import LearningLaw

__all__ = ['PDTypeLaw', 'ILCSettings', 'pd_type_update']


class PDTypeLaw(LearningLaw):
    """Δu_{k+1} = Q(Δu_k + L s_k), projected onto |Δu| <= current_limit_a [A or N].

    ``trial`` holds the trial_data signals (keys 't', 'r', 'y', 'v', 'e', 'u_fb',
    'u_ff', 'u'); s_k is ``trial['u_fb']`` ('feedback') or ``trial['e']`` ('error').
    """

    name = 'pd_type'

    def __init__(self, settings: ILCSettings, dt: float, current_limit_a: float = math.inf) -> None:
        super().__init__(dt, current_limit_a)
        self.settings = settings.validate(self.dt)

    @property
    def signal_key(self) -> str:
        """trial_data key of the learning signal."""
        return LEARNING_SIGNALS[self.settings.learning_signal]

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        """Δu_{k+1} from Δu_k and the data of trial k."""
        key = self.signal_key
        if key not in trial:
            raise ValueError(f'trial data has no {key!r} signal (needed for learning from '
                             f'{self.settings.learning_signal!r}); keys: {sorted(trial)}')
        return self._project(pd_type_update(delta_u, trial[key], self.dt, self.settings))
