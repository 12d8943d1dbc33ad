"""PD feedback law (pure Python, no rclpy).

u_fb = Kp·e + Kd·ė with e = r − y [m] and ė = ṙ − v [m/s], v the measured
velocity; u_fb is a motor current [A] (positive current pushes along +x).
"""

from __future__ import annotations

import math

__all__ = ['PDController']


class PDController:
    """PD feedback u = Kp·e + Kd·ė [A].

    Parameters
    ----------
    kp_a_per_m : proportional gain Kp [A/m], finite and >= 0.
    kd_as_per_m : derivative gain Kd [A·s/m], finite and >= 0.
    """

    __slots__ = ('kp_a_per_m', 'kd_as_per_m')

    def __init__(self, kp_a_per_m: float, kd_as_per_m: float) -> None:
        for name, value in (('kp_a_per_m', kp_a_per_m), ('kd_as_per_m', kd_as_per_m)):
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f'{name} must be a number, got {value!r}') from None
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        self.kp_a_per_m = float(kp_a_per_m)
        self.kd_as_per_m = float(kd_as_per_m)

    def command(self, e_m: float, e_dot_mps: float) -> float:
        """Feedback current [A] for the error e = r − y [m] and ė = ṙ − v [m/s]."""
        return self.kp_a_per_m * e_m + self.kd_as_per_m * e_dot_mps

    def __repr__(self) -> str:
        return f'PDController(kp_a_per_m={self.kp_a_per_m!r}, kd_as_per_m={self.kd_as_per_m!r})'
