"""The check of one ``slider/command`` of slider_sim: the motor names in joint_names
order, one finite current [A] per joint. No rclpy.
"""
from __future__ import annotations

import math
from typing import Sequence

__all__ = ['command_problem']


def command_problem(names: Sequence[str], currents: Sequence[float], motors: Sequence[str],
                    joints: Sequence[str], where: str) -> tuple[str, str] | None:
    """What is wrong with a command of motor ``names`` and ``currents`` [A] for the
    ``motors`` of ``joints`` (``where``: 'trial k sample n'): (kind, message), kind
    'names', 'count' or 'value'; None for a good one. The message ends where the caller
    adds its count.
    """
    if list(names) != list(motors):
        return ('names', f'{where}: command names {list(names)}, expected {list(motors)} (the '
                f'motors of joint_names {list(joints)}, in order); ignored')
    if len(currents) != len(motors):
        return ('count', f'{where}: command has {len(currents)} effort values, expected '
                f'{len(motors)} (motor current [A] of {list(motors)}); ignored')
    for motor, current in zip(motors, currents):
        if not math.isfinite(current):
            return ('value', f'{where}: non-finite motor current {current!r} A of {motor} '
                    'ignored')
    return None
