"""rclpy side of :mod:`ilc_motion_common.array_codec`: the message factory over the
rclpy classes (``float64[]`` fields as ``array.array``: a copy of ~µs, not the ~ms of a
list check), and the ``/diagnostics`` status of a trial's lockstep health.
"""
from __future__ import annotations

import array
import importlib
import math
from typing import Any, Mapping, Sequence

import numpy as np

from .array_codec import Health, phase_name


class RclpyFactory:
    """:class:`~ilc_motion_common.array_codec.MessageFactory` of the rclpy classes."""

    _classes: dict[str, Any] = {}

    def new(self, msgtype: str, **fields: Any) -> Any:
        cls = self._classes.get(msgtype)
        if cls is None:
            pkg, _, name = msgtype.split('/')
            cls = self._classes[msgtype] = getattr(importlib.import_module(f'{pkg}.msg'), name)
        return cls(**fields)

    def floats(self, values: np.ndarray) -> array.array:
        return array.array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


#: The factory the nodes use.
RCLPY = RclpyFactory()

#: ``/diagnostics`` status name of the controller's per-trial lockstep health.
LOCKSTEP_STATUS_NAME = 'pd_controller: lockstep'


def _sci(value: float) -> str:
    return f'{value:.6e}' if math.isfinite(value) else 'nan'


def lockstep_diagnostics(trial: int, phase: int, health: Health, max_abs_error_m: float,
                         stamp: Any = None, hardware_id: str = 'slider',
                         max_abs_error_per_joint_m: Mapping[str, float] | None = None,
                         refused: Mapping[str, int] | None = None) -> Any:
    """diagnostic_msgs/DiagnosticArray with one status for trial k: level OK (nothing
    unexpected), WARN (valid, but duplicates / stale / bad states, or a second, different
    Δu refused: ``refused['feedforwards_refused']``), ERROR (invalid: lost samples or a
    conflicting duplicate); the counters as key/values (``refused``'s counts among
    them), the overall max|e| [m] and, with several joints, ``max_abs_error_m.<joint>``
    for each joint (``hardware_id``: the joint names, comma-separated).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    if not health.valid:
        level, text = DiagnosticStatus.ERROR, f'trial {trial} invalid (not learned)'
    elif not health.clean:
        level, text = DiagnosticStatus.WARN, f'trial {trial}: unexpected states'
    elif refused and refused.get('feedforwards_refused'):
        level, text = (DiagnosticStatus.WARN,
                       f'trial {trial}: a second, different feed-forward refused')
    else:
        level, text = DiagnosticStatus.OK, f'trial {trial}: clean lockstep'
    values = {'trial': trial, 'phase': phase_name(phase), 'valid': int(health.valid),
              'lost': health.lost, 'duplicates': health.dup, 'stale': health.stale,
              'bad': health.bad,
              'max_abs_error_m': _sci(max_abs_error_m), **(refused or {})}
    if max_abs_error_per_joint_m is not None and len(max_abs_error_per_joint_m) > 1:
        values.update({f'max_abs_error_m.{joint}': _sci(float(peak))
                       for joint, peak in max_abs_error_per_joint_m.items()})
    status = DiagnosticStatus(level=level, name=LOCKSTEP_STATUS_NAME, message=text,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    out = DiagnosticArray(status=[status])
    if stamp is not None:
        out.header.stamp = stamp
    return out


def feedforward_message(k: int, values: np.ndarray, key: Any = None, **fields: Any) -> Any:
    """ilc_interfaces/Feedforward Δu_k [A] ((n_joints, N), or (N,) for one joint;
    ``fields``: learning_state, best_trial, law, joint_names), tagged with ``key``.
    """
    from .array_codec import Feedforward, feedforward_msg
    return feedforward_msg(RCLPY, Feedforward(int(k), np.asarray(values), **fields), key)


def trial_data_message(k: int, signals: Any, phase: int | None = None,
                       health: Health | None = None, key: Any = None,
                       dt_s: float | None = None,
                       joint_names: Sequence[str] | None = None) -> Any:
    """ilc_interfaces/TrialData of trial k (phase default: the plan's rule without
    LFFC, PD for k = 0 else ILC; dt from ``signals['t']`` unless given; signals as
    :func:`~ilc_motion_common.array_codec.trial_data_msg` takes them).
    """
    from .array_codec import PHASE_ILC, PHASE_PD, trial_data_msg
    if phase is None:
        phase = PHASE_PD if k == 0 else PHASE_ILC
    if dt_s is None:
        t = np.asarray(signals['t'], dtype=np.float64)
        dt_s = float(t[1] - t[0]) if t.size > 1 else 1e-3
    return trial_data_msg(RCLPY, int(k), phase, dt_s, signals, health or Health(), key,
                          joint_names=joint_names)
