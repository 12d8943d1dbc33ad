"""The once-per-trial protocol in ``ilc_interfaces`` messages, as plain data.

Pure Python and numpy (no rclpy): messages are built through a
:class:`MessageFactory` (rclpy classes in :mod:`ilc_motion_common.messages`, a
rosbags typestore in ``scripts/ilc_motion/synthetic.py``) and read by attribute
access only, so the same readers decode an rclpy message and a rosbags one.

- ``trial/start`` (``ilc_interfaces/TrialStart``): trial k, seq, samples N, phase.
- ``ilc/trial_data`` (``ilc_interfaces/TrialData``): trial k, phase, dt, one
  ``Signal`` per name (unit in :data:`SIGNAL_UNITS`), the ``LockstepHealth`` counters.
- ``ilc/feedforward`` (``ilc_interfaces/Feedforward``): Δu_k [A], learning state,
  best trial.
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
    """The trial data of trial k: phase, dt [s], signals by name, lockstep health."""

    trial: int
    phase: int
    dt_s: float
    signals: dict[str, np.ndarray]
    health: Health = field(default_factory=Health)
    units: dict[str, str] = field(default_factory=dict)


def trial_data_msg(factory: MessageFactory, trial: int, phase: int, dt_s: float,
                   signals: Mapping[str, np.ndarray], health: Health,
                   key: GraphKey | None = None, stamp: Any = None) -> Any:
    """A TrialData message; ``signals`` must hold every name in TRIAL_SIGNALS (others,
    e.g. an LFFC trial's ``u_lffc``, follow in the mapping's order; units from
    :data:`SIGNAL_UNITS`, '' for an unknown name). ``stamp``: builtin_interfaces/Time.
    """
    phase_name(phase)
    missing = [name for name in TRIAL_SIGNALS if name not in signals]
    if missing:
        raise CodecError(f'trial data lacks signals {missing}')
    names = list(TRIAL_SIGNALS) + [str(s) for s in signals if s not in TRIAL_SIGNALS]
    rows = [np.asarray(signals[name], dtype=np.float64).ravel() for name in names]
    n = rows[0].size
    if any(row.size != n for row in rows):
        raise CodecError('trial signals differ in length: '
                         + ', '.join(f'{s}={r.size}' for s, r in zip(names, rows)))
    if any(not name for name in names):
        raise CodecError('a signal name is empty')
    sig = [factory.new('ilc_interfaces/msg/Signal', name=name,
                       joint='' if name == 't' else SLIDER_JOINT,
                       unit=SIGNAL_UNITS.get(name, ''), values=factory.floats(row))
           for name, row in zip(names, rows)]
    h = factory.new('ilc_interfaces/msg/LockstepHealth', valid=bool(health.valid),
                    lost=int(health.lost), duplicates=int(health.dup), stale=int(health.stale),
                    bad=int(health.bad), latency_p50_s=float('nan'),
                    latency_p99_s=float('nan'), latency_max_s=float('nan'))
    header = factory.new('std_msgs/msg/Header') if stamp is None else \
        factory.new('std_msgs/msg/Header', stamp=stamp)
    msg = factory.new(TRIAL_DATA_TYPE, header=header, trial=int(trial), phase=int(phase),
                      dt_s=float(dt_s), samples=int(n), joint_names=[SLIDER_JOINT],
                      signals=sig, health=h)
    msg.header.frame_id = _frame_id(int(trial), key, _KIND_TRIAL, _trial_parts(msg))
    return msg


def trial_data_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The TrialData carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_TRIAL, _trial_parts(msg))


def read_trial_data(msg: Any) -> Trial:
    """The trial in a TrialData (signals as float64 arrays, views where possible);
    CodecError when a signal's length is not ``samples`` or a name repeats.
    """
    n = int(msg.samples)
    signals: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for s in msg.signals:
        values = s.values
        arr = np.frombuffer(values, dtype=np.float64) if hasattr(values, 'typecode') \
            else np.asarray(values, dtype=np.float64)
        if arr.size != n:
            raise CodecError(f'signal {s.name!r} has {arr.size} values, samples is {n}')
        if s.name in signals:
            raise CodecError(f'signal {s.name!r} appears twice')
        signals[s.name] = arr
        units[s.name] = s.unit
    h = msg.health
    health = Health(bool(h.valid), int(h.lost), int(h.duplicates), int(h.stale), int(h.bad))
    phase_name(msg.phase)
    return Trial(int(msg.trial), int(msg.phase), float(msg.dt_s), signals, health, units)


# -- ilc/feedforward ---------------------------------------------------------------------------

@dataclass
class Feedforward:
    """Δu_k [A] for trial k; learning state (LEARNING / FROZEN / DISABLED), best trial
    (-1 = none).
    """

    trial: int
    values: np.ndarray
    learning_state: int = LEARNING
    best_trial: int = -1
    law: str = ''


def feedforward_msg(factory: MessageFactory, ff: Feedforward,
                    key: GraphKey | None = None) -> Any:
    """A Feedforward message (one joint, unit A), tagged with ``key``."""
    values = np.ascontiguousarray(ff.values, dtype=np.float64).ravel()
    msg = factory.new(FEEDFORWARD_TYPE, header=factory.new('std_msgs/msg/Header'),
                      trial=int(ff.trial), joint_names=[SLIDER_JOINT], unit='A',
                      samples=int(values.size), values=factory.floats(values),
                      learning_state=int(ff.learning_state), best_trial=int(ff.best_trial),
                      law=str(ff.law))
    msg.header.frame_id = _frame_id(int(ff.trial), key, _KIND_FF, _ff_parts(msg))
    return msg


def feedforward_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The Feedforward carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_FF, _ff_parts(msg))


def read_feedforward(msg: Any) -> Feedforward:
    """The Δu in a Feedforward; CodecError when it is not one joint of ``samples``
    values in A.
    """
    values = msg.values
    arr = np.frombuffer(values, dtype=np.float64) if hasattr(values, 'typecode') \
        else np.asarray(values, dtype=np.float64)
    if len(msg.joint_names) > 1:
        raise CodecError(f'feed-forward for {len(msg.joint_names)} joints, expected 1')
    if arr.size != int(msg.samples):
        raise CodecError(f'feed-forward has {arr.size} values, samples is {msg.samples}')
    if msg.unit not in ('A', ''):
        raise CodecError(f'feed-forward unit {msg.unit!r}, expected A')
    return Feedforward(int(msg.trial), arr, int(msg.learning_state), int(msg.best_trial),
                       str(msg.law))


# -- lffc/parameters and ilc/learner_status ----------------------------------------------------

def sign_command_timing(msg: Any, key: GraphKey | None) -> Any:
    """Tag a CommandTiming (``slider/command_timing``) with ``key`` in its frame_id."""
    msg.header.frame_id = _frame_id(int(msg.trial), key, _KIND_TIMING, _timing_parts(msg))
    return msg


def command_timing_authentic(msg: Any, key: GraphKey | None) -> bool:
    """The CommandTiming carries the graph key's tag (always True without a key)."""
    return _authentic(msg, key, _KIND_TIMING, _timing_parts(msg))


def lffc_parameters_msg(factory: MessageFactory, trial: int, sample: int,
                        parameters: Sequence[float]) -> Any:
    """LffcParameters (a_m [A·s²/m], b_m [A·s/m], c_m [A], d_m [A]) after ``sample``
    samples of trial ``trial``'s adaptation.
    """
    a, b, c, d = (float(v) for v in parameters)
    return factory.new(LFFC_PARAMETERS_TYPE, header=factory.new('std_msgs/msg/Header'),
                       trial=int(trial), sample=int(sample), a_m=a, b_m=b, c_m=c, d_m=d)


def lffc_parameter_values(msg: Any) -> tuple[float, float, float, float]:
    """(a_m, b_m, c_m, d_m) of an LffcParameters."""
    return (float(msg.a_m), float(msg.b_m), float(msg.c_m), float(msg.d_m))
