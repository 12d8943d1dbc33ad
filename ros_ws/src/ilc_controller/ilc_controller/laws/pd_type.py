"""PD-type law (paper eq. 14-23): ``ilc.PDTypeILC`` behind the common interface.

The arithmetic is ``ilc.pd_type_update`` unchanged; only the current-limit
projection is added (no limit by default, so the output is the same to the digit).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ..ilc import ILCSettings, PDTypeILC, pd_type_update
from .base import LearningLaw

__all__ = ['PDTypeLaw', 'ILCSettings', 'PDTypeILC', 'pd_type_update']


class PDTypeLaw(LearningLaw):
    """Δu_{k+1} = Q(Δu_k + L s_k), projected onto |Δu| <= current_limit_a [A]."""

    name = 'pd_type'

    def __init__(self, settings: ILCSettings, dt: float, current_limit_a: float = math.inf) -> None:
        super().__init__(dt, current_limit_a)
        self._ilc = PDTypeILC(settings, dt)
        self.settings = self._ilc.settings

    @property
    def signal_key(self) -> str:
        """trial_data key of the learning signal."""
        return self._ilc.signal_key

    def update(self, delta_u: np.ndarray, trial: Mapping[str, np.ndarray]) -> np.ndarray:
        return self._project(self._ilc.update(delta_u, trial))
