"""The values of the once-per-trial protocol (``ilc_interfaces``): the trial's signals
and their units, the phases, the learning states, the message type names; the codec's
error and the factory through which messages are built (:mod:`.array_codec`).
"""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np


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
