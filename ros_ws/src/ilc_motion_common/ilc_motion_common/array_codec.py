"""The once-per-trial protocol in ``ilc_interfaces`` messages, as plain data.

Pure Python and numpy (no rclpy): messages are built through a
:class:`MessageFactory` (rclpy classes in :mod:`ilc_motion_common.messages`, a
rosbags typestore in ``ilc_motion/synthetic.py``) and read by attribute
access only, so the same readers decode an rclpy message and a rosbags one.

- ``trial/start`` (``ilc_interfaces/TrialStart``): trial k, seq, samples N, phase.
- ``ilc/trial_data`` (``ilc_interfaces/TrialData``): trial k, phase, dt, the joint
  names, ``t`` once (joint '') and every other signal once per joint, joint by joint
  (unit in :data:`SIGNAL_UNITS`), the ``LockstepHealth`` counters.
- ``ilc/feedforward`` (``ilc_interfaces/Feedforward``): Δu_k [A] of every joint
  (joint-major), learning state, best trial.

Several joints (docs/ARCHITECTURE.md, "Several joints"): in Python a per-joint signal
is a float64 array of shape (n_joints, N), row j = joint j, also for one joint; ``t``
is 1-D (N,).
- ``lffc/parameters`` (``ilc_interfaces/LffcParameters``), ``ilc/learner_status``
  (``ilc_interfaces/LearnerStatus``).

With a graph key, trial start, trial data and feed-forward carry the tag in
``header.frame_id = "<k>:<tag>"`` (:mod:`ilc_motion_common.graph_auth`), the tag over
the fields that steer (see :func:`trial_data_digest_parts` etc.).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from .graph_auth import COMMAND_TIMING as _KIND_TIMING
from .graph_auth import FEEDFORWARD as _KIND_FF
from .graph_auth import TRIAL_DATA as _KIND_TRIAL
from .graph_auth import TRIAL_START as _KIND_START
from .graph_auth import GraphKey, sample_frame_id, sample_tag, sample_trial
from .topics import SLIDER_JOINT

#: Signals of a trial, in their order in ``ilc/trial_data``.
TRIAL_SIGNALS: tuple[str, ...] = ('t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u')

#: SI unit of each signal the controller publishes (the LFFC ones in LFFC trials).
SIGNAL_UNITS: dict[str, str] = {
    't': 's', 'r': 'm', 'y': 'm', 'v': 'm/s', 'e': 'm', 'u_fb': 'A', 'u_ff': 'A', 'u': 'A',
    'u_lffc': 'A', 'lffc_a_m': 'A*s^2/m', 'lffc_b_m': 'A*s/m', 'lffc_c_m': 'A',
    'lffc_d_m': 'A',
}

# Phases (the values of ilc_interfaces/TrialData PHASE_*; TrialStart.phase uses them).
PHASE_PD = 0
PHASE_LFFC = 1
PHASE_ILC = 2
PHASE_EXCITATION = 3
#: Phase value -> name (summary rows, progress table, report).
PHASE_NAMES: dict[int, str] = {PHASE_PD: 'pd', PHASE_LFFC: 'lffc', PHASE_ILC: 'ilc',
                               PHASE_EXCITATION: 'excitation'}
#: Ends the ``law`` field of a Feedforward that is an excitation input (the model-free
#: law's feed-forward for an EXCITATION trial), e.g. ``model_free/excitation``.
EXCITATION_LAW_SUFFIX = '/excitation'

# Learning states (ilc_interfaces/Feedforward LEARNING / FROZEN / DISABLED).
LEARNING = 0
FROZEN = 1
DISABLED = 2
LEARNING_STATES: dict[int, str] = {LEARNING: 'learning', FROZEN: 'frozen',
                                   DISABLED: 'disabled'}

TRIAL_START_TYPE = 'ilc_interfaces/msg/TrialStart'
TRIAL_DATA_TYPE = 'ilc_interfaces/msg/TrialData'
FEEDFORWARD_TYPE = 'ilc_interfaces/msg/Feedforward'
LEARNER_STATUS_TYPE = 'ilc_interfaces/msg/LearnerStatus'
LFFC_PARAMETERS_TYPE = 'ilc_interfaces/msg/LffcParameters'
COMMAND_TIMING_TYPE = 'ilc_interfaces/msg/CommandTiming'
SAMPLE_BATCH_TYPE = 'ilc_interfaces/msg/SampleBatch'


class CodecError(ValueError):
    """A message does not match the documented layout."""


def phase_name(phase: int) -> str:
    """'pd' / 'lffc' / 'ilc' / 'excitation'; CodecError for another value."""
    try:
        return PHASE_NAMES[int(phase)]
    except KeyError:
        raise CodecError(f'unknown phase {phase!r} (known: {PHASE_NAMES})') from None


class MessageFactory(Protocol):
    """Builds messages of one ROS binding (rclpy classes, or a rosbags typestore)."""

    def new(self, msgtype: str, **fields: Any) -> Any:
        """A message of ``'pkg/msg/Name'`` with ``fields``."""

    def floats(self, values: np.ndarray) -> Any:
        """A ``float64[]`` field value of this binding."""


# -- digests (what the tag covers) -----------------------------------------------------------

def _text(value: str) -> bytes:
    raw = value.encode()
    return struct.pack('<I', len(raw)) + raw


def _f64(values: Any) -> bytes:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float64)).tobytes()


def _start_parts(trial: int, seq: int, samples: int, phase: int) -> tuple[bytes, ...]:
    return (struct.pack('<IIIB', trial, seq, samples, phase),)


def _trial_parts(msg: Any) -> tuple[bytes, ...]:
    h = msg.health
    parts = [struct.pack('<IBdI', int(msg.trial), int(msg.phase), float(msg.dt_s),
                         int(msg.samples)),
             struct.pack('<?IIII', bool(h.valid), int(h.lost), int(h.duplicates),
                         int(h.stale), int(h.bad))]
    parts += [_text(j) for j in msg.joint_names]
    for s in msg.signals:
        parts += [_text(s.name), _text(s.joint), _text(s.unit), _f64(s.values)]
    return tuple(parts)


def _ff_parts(msg: Any) -> tuple[bytes, ...]:
    parts = [struct.pack('<IIBi', int(msg.trial), int(msg.samples), int(msg.learning_state),
                         int(msg.best_trial)), _text(msg.unit), _text(msg.law)]
    parts += [_text(j) for j in msg.joint_names]
    parts.append(_f64(msg.values))
    return tuple(parts)


def _timing_parts(msg: Any) -> tuple[bytes, ...]:
    return (struct.pack('<I?dIIIIIdddd', int(msg.trial), bool(msg.complete), float(msg.dt_s),
                        int(msg.samples), int(msg.commands_on_time), int(msg.commands_late),
                        int(msg.commands_missing), int(msg.commands_duplicate),
                        float(msg.latency_p50_s), float(msg.latency_p99_s),
                        float(msg.latency_max_s), float(msg.wake_late_max_s)),)


def _frame_id(trial: int, key: GraphKey | None, kind: bytes, parts: Sequence[bytes]) -> str:
    return sample_frame_id(trial, None if key is None else key.tag(kind, *parts))


def _authentic(msg: Any, key: GraphKey | None, kind: bytes, parts: Sequence[bytes]) -> bool:
    """True without a key; with one, the frame_id names the message's trial and holds
    the right tag.
    """
    if key is None:
        return True
    frame_id = msg.header.frame_id
    return (sample_trial(frame_id) == int(msg.trial)
            and key.same(sample_tag(frame_id), key.tag(kind, *parts)))


# -- trial/start -------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrialStart:
    """``trial/start``: start trial ``trial`` of ``samples`` samples (0 = unknown) in
    ``phase``; ``seq`` grows with every start of the run.
    """

    trial: int
    seq: int
    samples: int
    phase: int


def trial_start_msg(factory: MessageFactory, start: TrialStart,
                    key: GraphKey | None = None) -> Any:
    """A TrialStart message, tagged with ``key`` (over trial, seq, samples, phase)."""
    phase_name(start.phase)
    parts = _start_parts(start.trial, start.seq, start.samples, start.phase)
    header = factory.new('std_msgs/msg/Header',
                         frame_id=_frame_id(start.trial, key, _KIND_START, parts))
    return factory.new(TRIAL_START_TYPE, header=header, trial=int(start.trial),
                       seq=int(start.seq), samples=int(start.samples), phase=int(start.phase))


def read_trial_start(msg: Any, key: GraphKey | None) -> TrialStart:
    """The start in a TrialStart; ValueError when, with a key, its tag is wrong."""
    start = TrialStart(int(msg.trial), int(msg.seq), int(msg.samples), int(msg.phase))
    if not _authentic(msg, key, _KIND_START,
                      _start_parts(start.trial, start.seq, start.samples, start.phase)):
        raise ValueError(f'trial {start.trial}, seq {start.seq}: missing or wrong tag')
    return start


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


def _joint_list(joint_names: Sequence[str] | None) -> list[str]:
    """The joint names of a message to build (default: the one slider); CodecError
    for an empty list, an empty or a repeated name.
    """
    names = [SLIDER_JOINT] if joint_names is None else [str(j) for j in joint_names]
    _check_joint_names(names)
    return names


def _check_joint_names(names: Sequence[str]) -> None:
    if not names:
        raise CodecError('no joint names')
    if any(not j for j in names):
        raise CodecError(f'joint_names {list(names)} holds an empty name')
    if len(set(names)) != len(names):
        raise CodecError(f'joint_names {list(names)} names a joint twice')


def _per_joint(name: str, values: Any, n_joints: int) -> np.ndarray:
    """``values`` as an (n_joints, N) float64 array (1-D accepted for one joint)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 1 and n_joints == 1:
        return arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[0] != n_joints:
        raise CodecError(f'{name} has shape {arr.shape}, expected ({n_joints}, N): one row '
                         'per joint')
    return arr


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


def _floats(values: Any) -> np.ndarray:
    """A ``float64[]`` field as a float64 array (a view of an rclpy array.array)."""
    return np.frombuffer(values, dtype=np.float64) if hasattr(values, 'typecode') \
        else np.asarray(values, dtype=np.float64)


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


# -- ilc/feedforward ---------------------------------------------------------------------------

@dataclass
class Feedforward:
    """Δu_k [A] for trial k, shape (n_joints, N) (row j = ``joint_names[j]``; a 1-D
    (N,) array is one joint's when building); learning state (LEARNING / FROZEN /
    DISABLED), best trial (-1 = none).
    """

    trial: int
    values: np.ndarray
    learning_state: int = LEARNING
    best_trial: int = -1
    law: str = ''
    joint_names: tuple[str, ...] = (SLIDER_JOINT,)


def feedforward_msg(factory: MessageFactory, ff: Feedforward,
                    key: GraphKey | None = None) -> Any:
    """A Feedforward message (unit A, ``values`` joint-major, ``samples`` = N per
    joint), tagged with ``key``.
    """
    joints = _joint_list(ff.joint_names)
    rows = _per_joint('feed-forward', ff.values, len(joints))
    values = np.ascontiguousarray(rows).ravel()
    msg = factory.new(FEEDFORWARD_TYPE, header=factory.new('std_msgs/msg/Header'),
                      trial=int(ff.trial), joint_names=joints, unit='A',
                      samples=int(rows.shape[1]), values=factory.floats(values),
                      learning_state=int(ff.learning_state), best_trial=int(ff.best_trial),
                      law=str(ff.law))
    msg.header.frame_id = _frame_id(int(ff.trial), key, _KIND_FF, _ff_parts(msg))
    return msg


def feedforward_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The Feedforward carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_FF, _ff_parts(msg))


def read_feedforward(msg: Any) -> Feedforward:
    """The Δu in a Feedforward, values (n_joints, N) [A] (a view of the message);
    CodecError when the joint names are empty or repeat, the value count is not
    n_joints·samples, or the unit is not A.
    """
    arr = _floats(msg.values)
    joints = tuple(str(j) for j in msg.joint_names)
    _check_joint_names(joints)
    n = int(msg.samples)
    if arr.size != len(joints) * n:
        raise CodecError(f'feed-forward has {arr.size} values, expected {len(joints)} '
                         f'joints x samples {n} = {len(joints) * n}')
    if msg.unit not in ('A', ''):
        raise CodecError(f'feed-forward unit {msg.unit!r}, expected A')
    return Feedforward(int(msg.trial), arr.reshape(len(joints), n), int(msg.learning_state),
                       int(msg.best_trial), str(msg.law), joints)


# -- lffc/parameters and ilc/learner_status ----------------------------------------------------

def sign_command_timing(msg: Any, key: GraphKey | None) -> Any:
    """Tag a CommandTiming (``slider/command_timing``) with ``key`` in its frame_id."""
    msg.header.frame_id = _frame_id(int(msg.trial), key, _KIND_TIMING, _timing_parts(msg))
    return msg


def command_timing_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The CommandTiming carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_TIMING, _timing_parts(msg))


def lffc_parameters_msg(factory: MessageFactory, trial: int, sample: int,
                        parameters: Any, joint_names: Sequence[str] | None = None) -> Any:
    """LffcParameters after ``sample`` samples of trial ``trial``'s adaptation:
    ``parameters`` (n_joints, 4) rows (a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A]) in
    ``joint_names`` order (default the one slider; one 4-tuple accepted for it).
    """
    joints = _joint_list(joint_names)
    p = np.asarray(parameters, dtype=np.float64)
    if p.shape == (4,) and len(joints) == 1:
        p = p.reshape(1, 4)
    if p.shape != (len(joints), 4):
        raise CodecError(f'LFFC parameters have shape {p.shape}, expected ({len(joints)}, 4)')
    floats = factory.floats
    return factory.new(LFFC_PARAMETERS_TYPE, header=factory.new('std_msgs/msg/Header'),
                       trial=int(trial), sample=int(sample), joint_names=joints,
                       a_m=floats(p[:, 0]), b_m=floats(p[:, 1]), c_m=floats(p[:, 2]),
                       d_m=floats(p[:, 3]))


def lffc_parameter_values(msg: Any) -> np.ndarray:
    """(n_joints, 4) rows (a_m, b_m, c_m, d_m) of an LffcParameters, in its
    ``joint_names`` order; CodecError when the arrays do not have one value per joint.
    """
    joints = list(msg.joint_names)
    cols = [_floats(getattr(msg, f)) for f in ('a_m', 'b_m', 'c_m', 'd_m')]
    if any(c.size != len(joints) for c in cols) or not joints:
        raise CodecError(f'LFFC parameters for joints {joints}: a_m, b_m, c_m, d_m have '
                         f'{[c.size for c in cols]} values, expected one per joint')
    return np.stack(cols, axis=1)
