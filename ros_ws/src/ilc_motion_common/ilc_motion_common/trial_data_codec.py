"""``ilc/trial_data`` (``ilc_interfaces/TrialData``) as plain data: trial k, phase, dt,
the joint names, ``t`` once (joint '') and every other signal once per joint, joint by
joint (unit in :data:`.protocol_values.SIGNAL_UNITS`), the ``LockstepHealth`` counters;
a per-joint signal is a float64 array (n_joints, N).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .graph_auth import TRIAL_DATA as _KIND_TRIAL
from .graph_auth import GraphKey
from .topics import SLIDER_JOINT

from .codec_parts import (_authentic, _check_joint_names, _floats, _frame_id,
                          _joint_list, _per_joint, _trial_parts)
from .protocol_values import (SIGNAL_UNITS, TRIAL_DATA_TYPE, TRIAL_SIGNALS,
                              CodecError, MessageFactory, phase_name)

# -- ilc/trial_data ----------------------------------------------------------------------------


@dataclass
class Health:
    """Lockstep counters of one trial (``ilc_interfaces/LockstepHealth``)."""

    valid: bool = True
    lost: int = 0
    dup: int = 0
    stale: int = 0
    bad: int = 0

    @property
    def clean(self) -> bool:
        return not (self.lost or self.dup or self.stale or self.bad)

    def describe(self) -> str:
        return (f'valid={int(self.valid)}, lost={self.lost}, dup={self.dup}, '
                f'stale={self.stale}, bad={self.bad}')


@dataclass
class Trial:
    """The trial data of trial k: phase, dt [s], signals by name, lockstep health,
    joint names.

    ``signals['t']`` has shape (N,) [s]; every other signal (n_joints, N), row j =
    ``joint_names[j]``.
    """

    trial: int
    phase: int
    dt_s: float
    signals: dict[str, np.ndarray]
    health: Health = field(default_factory=Health)
    units: dict[str, str] = field(default_factory=dict)
    joint_names: tuple[str, ...] = (SLIDER_JOINT,)

    def joint_signals(self, joint: str) -> dict[str, np.ndarray]:
        """Joint ``joint``'s signals as 1-D (N,) views (``t`` included): what a
        one-joint law or figure takes. CodecError for a joint not in the trial.
        """
        try:
            j = self.joint_names.index(joint)
        except ValueError:
            raise CodecError(f"joint {joint!r} is not in the trial's joint_names "
                             f'{list(self.joint_names)}') from None
        return {name: values if values.ndim == 1 else values[j]
                for name, values in self.signals.items()}


def trial_data_msg(factory: MessageFactory, trial: int, phase: int, dt_s: float,
                   signals: Mapping[str, np.ndarray], health: Health,
                   key: GraphKey | None = None, stamp: Any = None,
                   joint_names: Sequence[str] | None = None) -> Any:
    """A TrialData message; ``signals`` must hold every name in TRIAL_SIGNALS (others,
    e.g. an LFFC trial's ``u_lffc``, follow in the mapping's order; units from
    :data:`SIGNAL_UNITS`, '' for an unknown name). ``t`` [s] has shape (N,), every
    other signal (n_joints, N) (1-D (N,) accepted for one joint); ``joint_names``
    default ``['slider']``. The message holds ``t`` (joint '') once, then each joint's
    signals in order. ``stamp``: builtin_interfaces/Time.
    """
    phase_name(phase)
    joints = _joint_list(joint_names)
    missing = [name for name in TRIAL_SIGNALS if name not in signals]
    if missing:
        raise CodecError(f'trial data lacks signals {missing}')
    names = [str(s) for s in TRIAL_SIGNALS[1:]] + [str(s) for s in signals
                                                    if s not in TRIAL_SIGNALS]
    if any(not name for name in names):
        raise CodecError('a signal name is empty')
    t = np.asarray(signals['t'], dtype=np.float64).ravel()
    rows = {name: _per_joint(f'signal {name!r}', signals[name], len(joints)) for name in names}
    n = t.size
    if any(row.shape[1] != n for row in rows.values()):
        raise CodecError('trial signals differ in length: t=' + str(n) + ', '
                         + ', '.join(f'{s}={r.shape[1]}' for s, r in rows.items()))
    new, floats = factory.new, factory.floats
    sig = [new('ilc_interfaces/msg/Signal', name='t', joint='', unit=SIGNAL_UNITS['t'],
               values=floats(t))]
    for j, joint in enumerate(joints):
        sig += [new('ilc_interfaces/msg/Signal', name=name, joint=joint,
                    unit=SIGNAL_UNITS.get(name, ''), values=floats(rows[name][j]))
                for name in names]
    h = new('ilc_interfaces/msg/LockstepHealth', valid=bool(health.valid),
            lost=int(health.lost), duplicates=int(health.dup), stale=int(health.stale),
            bad=int(health.bad), latency_p50_s=float('nan'),
            latency_p99_s=float('nan'), latency_max_s=float('nan'))
    header = new('std_msgs/msg/Header') if stamp is None else \
        new('std_msgs/msg/Header', stamp=stamp)
    msg = new(TRIAL_DATA_TYPE, header=header, trial=int(trial), phase=int(phase),
              dt_s=float(dt_s), samples=int(n), joint_names=joints, signals=sig, health=h)
    msg.header.frame_id = _frame_id(int(trial), key, _KIND_TRIAL, _trial_parts(msg))
    return msg


def trial_data_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The TrialData carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_TRIAL, _trial_parts(msg))


def read_trial_data(msg: Any) -> Trial:
    """The trial in a TrialData: ``t`` (N,), every other signal (n_joints, N) in
    ``joint_names`` order (one joint: a view of the message's values).

    CodecError when a signal's length is not ``samples``, the joint names are empty
    or repeat, a signal names a joint not in ``joint_names`` (``t`` must have joint
    ''), a (name, joint) pair repeats, a signal does not cover every joint, or the
    units of one signal differ between joints.
    """
    n = int(msg.samples)
    joints = tuple(str(j) for j in msg.joint_names)
    _check_joint_names(joints)
    index = {joint: j for j, joint in enumerate(joints)}
    rows: dict[str, dict[int, np.ndarray]] = {}
    units: dict[str, str] = {}
    t: np.ndarray | None = None
    for s in msg.signals:
        name, joint = str(s.name), str(s.joint)
        arr = _floats(s.values)
        if arr.size != n:
            raise CodecError(f'signal {name!r} has {arr.size} values, samples is {n}')
        if name == 't':
            if joint:
                raise CodecError(f"signal 't' has joint {joint!r}, expected '' (trial-wide)")
            if t is not None:
                raise CodecError("signal 't' appears twice")
            t, units['t'] = arr, str(s.unit)
            continue
        j = index.get(joint)
        if j is None:
            raise CodecError(f'signal {name!r} is for joint {joint!r}, not in joint_names '
                             f'{list(joints)}')
        per_joint = rows.setdefault(name, {})
        if j in per_joint:
            raise CodecError(f'signal {name!r} of joint {joint!r} appears twice')
        if units.setdefault(name, str(s.unit)) != str(s.unit):
            raise CodecError(f'signal {name!r} has unit {s.unit!r} for joint {joint!r}, '
                             f'{units[name]!r} for another joint')
        per_joint[j] = arr
    signals: dict[str, np.ndarray] = {} if t is None else {'t': t}
    for name, per_joint in rows.items():
        if len(per_joint) != len(joints):
            lacking = [joint for joint, j in index.items() if j not in per_joint]
            raise CodecError(f'signal {name!r} lacks joint(s) {lacking} of joint_names '
                             f'{list(joints)}')
        signals[name] = (per_joint[0].reshape(1, n) if len(joints) == 1
                         else np.stack([per_joint[j] for j in range(len(joints))]))
    h = msg.health
    health = Health(bool(h.valid), int(h.lost), int(h.duplicates), int(h.stale), int(h.bad))
    phase_name(msg.phase)
    return Trial(int(msg.trial), int(msg.phase), float(msg.dt_s), signals, health, units,
                 joints)
