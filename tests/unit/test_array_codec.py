"""Round trips and error cases of the typed once-per-trial messages
(ilc_motion_common.array_codec), on a plain-object factory (no rclpy, no rosbags):
the codec reads messages by attribute only.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from ilc_motion_common.array_codec import (PHASE_ILC, PHASE_LFFC, PHASE_PD, SIGNAL_UNITS,
                                           TRIAL_SIGNALS, CodecError, Feedforward, Health,
                                           TrialStart, feedforward_msg, lffc_parameter_values,
                                           lffc_parameters_msg, phase_name, read_feedforward,
                                           read_trial_data, read_trial_start, trial_data_msg,
                                           trial_start_msg)
from ilc_motion_common.lockstep import LockstepCounters


class Plain:
    """MessageFactory of plain objects (a Header gets its default fields)."""

    def new(self, msgtype, **fields):
        if msgtype == 'std_msgs/msg/Header':
            fields.setdefault('frame_id', '')
            fields.setdefault('stamp', None)
        return SimpleNamespace(msgtype=msgtype, **fields)

    def floats(self, values):
        return np.array(values, dtype=np.float64)


F = Plain()


def signals(n=4):
    return {name: np.arange(n, dtype=float) + 10 * i for i, name in enumerate(TRIAL_SIGNALS)}


def test_trial_round_trip_keeps_every_signal_in_order_with_units_and_health():
    sig = signals()
    sig['u_lffc'] = np.full(4, 0.5)
    health = Health(True, 0, 1, 2, 0)
    msg = trial_data_msg(F, 3, PHASE_LFFC, 1e-3, sig, health)
    assert msg.header.frame_id == '3'            # no key: "<k>"
    assert [s.name for s in msg.signals] == list(TRIAL_SIGNALS) + ['u_lffc']
    assert [s.unit for s in msg.signals][:3] == ['s', 'm', 'm']
    assert msg.health.duplicates == 1 and msg.health.stale == 2
    trial = read_trial_data(msg)
    assert (trial.trial, trial.phase, trial.dt_s) == (3, PHASE_LFFC, 1e-3)
    assert trial.health == health and trial.units['u_lffc'] == SIGNAL_UNITS['u_lffc']
    for name, values in sig.items():
        np.testing.assert_array_equal(trial.signals[name], values)


def test_trial_with_missing_or_ragged_signals_is_refused():
    sig = signals(3)
    with pytest.raises(CodecError, match='lacks'):
        trial_data_msg(F, 0, PHASE_PD, 1e-3, {k: v for k, v in sig.items() if k != 'y'},
                       Health())
    sig['e'] = np.zeros(2)
    with pytest.raises(CodecError, match='differ in length'):
        trial_data_msg(F, 0, PHASE_PD, 1e-3, sig, Health())
    msg = trial_data_msg(F, 0, PHASE_PD, 1e-3, signals(3), Health())
    msg.samples = 4
    with pytest.raises(CodecError, match='samples'):
        read_trial_data(msg)
    msg = trial_data_msg(F, 0, PHASE_PD, 1e-3, signals(3), Health())
    msg.phase = 9
    with pytest.raises(CodecError, match='phase'):
        read_trial_data(msg)


def test_feedforward_round_trip_and_size_check():
    ff = feedforward_msg(F, Feedforward(5, np.linspace(-1.0, 1.0, 7), learning_state=1,
                                        best_trial=2, law='pd_type'))
    assert ff.unit == 'A' and ff.samples == 7 and ff.header.frame_id == '5'
    got = read_feedforward(ff)
    assert (got.trial, got.learning_state, got.best_trial, got.law) == (5, 1, 2, 'pd_type')
    np.testing.assert_array_equal(got.values, np.linspace(-1.0, 1.0, 7))
    ff.samples = 8
    with pytest.raises(CodecError, match='samples'):
        read_feedforward(ff)


def test_trial_start_and_phases():
    msg = trial_start_msg(F, TrialStart(2, 7, 1000, PHASE_ILC))
    assert read_trial_start(msg, None) == TrialStart(2, 7, 1000, PHASE_ILC)
    assert [phase_name(p) for p in (PHASE_PD, PHASE_LFFC, PHASE_ILC)] == ['pd', 'lffc', 'ilc']
    with pytest.raises(CodecError, match='phase'):
        trial_start_msg(F, TrialStart(2, 7, 1000, 7))


def test_lffc_parameters_round_trip():
    msg = lffc_parameters_msg(F, 1, 100, (0.05, 0.5, 0.1, -0.3))
    assert (msg.trial, msg.sample) == (1, 100)
    assert lffc_parameter_values(msg) == (0.05, 0.5, 0.1, -0.3)


def test_counters_become_the_published_health():
    c = LockstepCounters()
    assert c.valid and c.clean and c.health() == Health()
    c.dup, c.stale = 1, 2
    assert c.health() == Health(True, 0, 1, 2, 0) and not c.health().clean
    c = LockstepCounters(lost=2)
    assert not c.valid and not c.health().valid
    assert not LockstepCounters(bad=1, conflicts=1).health().valid
    assert LockstepCounters(bad=5).health().valid   # bad states are not integrated: valid
