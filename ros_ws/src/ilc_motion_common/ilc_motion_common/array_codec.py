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

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .graph_auth import COMMAND_TIMING as _KIND_TIMING
from .graph_auth import FEEDFORWARD as _KIND_FF
from .graph_auth import TRIAL_START as _KIND_START
from .graph_auth import GraphKey
from .topics import SLIDER_JOINT

from .codec_parts import (_authentic, _check_joint_names, _ff_parts, _floats,
                          _frame_id, _joint_list, _per_joint, _start_parts, _timing_parts)
from .protocol_values import (COMMAND_TIMING_TYPE, DISABLED, EXCITATION_LAW_SUFFIX,
                              FEEDFORWARD_TYPE, FROZEN, LEARNER_STATUS_TYPE, LEARNING,
                              LEARNING_STATES, LFFC_PARAMETERS_TYPE, PHASE_EXCITATION,
                              PHASE_ILC, PHASE_LFFC, PHASE_NAMES, PHASE_PD,
                              SAMPLE_BATCH_TYPE, SIGNAL_UNITS, TRIAL_DATA_TYPE,
                              TRIAL_SIGNALS, TRIAL_START_TYPE, CodecError, MessageFactory,
                              phase_name)
from .trial_data_codec import (Health, Trial, read_trial_data, trial_data_authentic,
                               trial_data_msg)

__all__ = [
    'TRIAL_SIGNALS', 'SIGNAL_UNITS', 'PHASE_PD', 'PHASE_LFFC', 'PHASE_ILC', 'PHASE_EXCITATION',
    'PHASE_NAMES', 'EXCITATION_LAW_SUFFIX', 'LEARNING', 'FROZEN', 'DISABLED', 'LEARNING_STATES',
    'TRIAL_START_TYPE', 'TRIAL_DATA_TYPE', 'FEEDFORWARD_TYPE', 'LEARNER_STATUS_TYPE',
    'LFFC_PARAMETERS_TYPE', 'COMMAND_TIMING_TYPE', 'SAMPLE_BATCH_TYPE', 'CodecError',
    'phase_name', 'MessageFactory', 'TrialStart', 'trial_start_msg', 'read_trial_start', 'Health',
    'Trial', 'trial_data_msg', 'trial_data_authentic', 'read_trial_data', 'Feedforward',
    'feedforward_msg', 'feedforward_authentic', 'read_feedforward', 'sign_command_timing',
    'command_timing_authentic', 'lffc_parameters_msg', 'lffc_parameter_values',
]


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
