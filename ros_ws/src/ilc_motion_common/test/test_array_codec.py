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
    assert trial.joint_names == ('slider',)
    assert trial.signals['t'].shape == (4,) and trial.signals['r'].shape == (1, 4)
    for name, values in sig.items():
        np.testing.assert_array_equal(trial.signals[name], values if name == 't'
                                      else values.reshape(1, -1))
        np.testing.assert_array_equal(trial.joint_signals('slider')[name], values)
    with pytest.raises(CodecError, match="'x' is not in"):
        trial.joint_signals('x')


def two_joint_signals(n=4):
    """Signals of two joints: t (N,), every other signal (2, N), the rows different."""
    sig = {name: np.vstack([np.arange(n) + 10.0 * i, -np.arange(n) - 10.0 * i - 0.5])
           for i, name in enumerate(TRIAL_SIGNALS)}
    sig['t'] = np.arange(n) * 1e-3
    return sig


def test_two_joint_trial_round_trip_orders_the_signals_joint_by_joint():
    sig = two_joint_signals()
    sig['u_lffc'] = np.vstack([np.full(4, 0.5), np.full(4, -0.25)])
    msg = trial_data_msg(F, 2, PHASE_LFFC, 1e-3, sig, Health(), joint_names=['gx', 'gy'])
    assert msg.joint_names == ['gx', 'gy'] and msg.samples == 4
    per_joint = list(TRIAL_SIGNALS[1:]) + ['u_lffc']
    assert [(s.name, s.joint) for s in msg.signals] == (
        [('t', '')] + [(name, 'gx') for name in per_joint] + [(name, 'gy') for name in per_joint])
    trial = read_trial_data(msg)
    assert trial.joint_names == ('gx', 'gy') and list(trial.signals) == ['t'] + per_joint
    for name, values in sig.items():
        np.testing.assert_array_equal(trial.signals[name], values)
    gy = trial.joint_signals('gy')
    np.testing.assert_array_equal(gy['t'], sig['t'])
    np.testing.assert_array_equal(gy['e'], sig['e'][1])


def test_two_joint_trial_data_that_does_not_fit_its_joints_is_refused():
    def msg():
        return trial_data_msg(F, 2, PHASE_ILC, 1e-3, two_joint_signals(), Health(),
                              joint_names=['gx', 'gy'])

    with pytest.raises(CodecError, match=r'shape \(1, 4\), expected \(2, N\)'):
        bad = two_joint_signals()
        bad['y'] = bad['y'][:1]
        trial_data_msg(F, 2, PHASE_ILC, 1e-3, bad, Health(), joint_names=['gx', 'gy'])
    m = msg()                                     # joint gy lacks y
    m.signals = [s for s in m.signals if (s.name, s.joint) != ('y', 'gy')]
    with pytest.raises(CodecError, match=r"'y' lacks joint\(s\) \['gy'\]"):
        read_trial_data(m)
    m = msg()                                     # (e, gx) twice
    m.signals.append(next(s for s in m.signals if (s.name, s.joint) == ('e', 'gx')))
    with pytest.raises(CodecError, match="'e' of joint 'gx' appears twice"):
        read_trial_data(m)
    m = msg()                                     # a joint the trial does not name
    next(s for s in m.signals if (s.name, s.joint) == ('u', 'gy')).joint = 'gz'
    with pytest.raises(CodecError, match="joint 'gz', not in joint_names"):
        read_trial_data(m)
    m = msg()                                     # t belongs to no joint
    m.signals[0].joint = 'gx'
    with pytest.raises(CodecError, match="'t' has joint 'gx'"):
        read_trial_data(m)
    m = msg()
    m.joint_names = ['gx', 'gx']
    with pytest.raises(CodecError, match='twice'):
        read_trial_data(m)
    m = msg()
    m.joint_names = []
    with pytest.raises(CodecError, match='no joint names'):
        read_trial_data(m)
    with pytest.raises(CodecError, match='twice'):
        trial_data_msg(F, 2, PHASE_ILC, 1e-3, two_joint_signals(), Health(),
                       joint_names=['gx', 'gx'])


def test_the_tag_covers_each_signals_joint():
    from ilc_motion_common.array_codec import trial_data_authentic
    from ilc_motion_common.graph_auth import GraphKey
    key = GraphKey(bytes(range(32)))
    m = trial_data_msg(F, 2, PHASE_ILC, 1e-3, two_joint_signals(), Health(), key,
                       joint_names=['gx', 'gy'])
    assert trial_data_authentic(m, key)
    # swap the joints of two signals: same names, same values, other joints
    a, b = (next(s for s in m.signals if (s.name, s.joint) == ('r', j)) for j in ('gx', 'gy'))
    a.joint, b.joint = 'gy', 'gx'
    assert not trial_data_authentic(m, key)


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
    assert got.values.shape == (1, 7) and got.joint_names == ('slider',)
    np.testing.assert_array_equal(got.values[0], np.linspace(-1.0, 1.0, 7))
    ff.samples = 8
    with pytest.raises(CodecError, match='samples'):
        read_feedforward(ff)


def test_two_joint_feedforward_is_joint_major_and_its_length_is_checked():
    du = np.array([[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]])
    msg = feedforward_msg(F, Feedforward(4, du, joint_names=('gx', 'gy')))
    assert msg.samples == 3 and msg.joint_names == ['gx', 'gy']
    np.testing.assert_array_equal(msg.values, [1.0, 2.0, 3.0, -1.0, -2.0, -3.0])
    got = read_feedforward(msg)
    assert got.joint_names == ('gx', 'gy')
    np.testing.assert_array_equal(got.values, du)
    msg.values = msg.values[:5]
    with pytest.raises(CodecError, match=r'5 values, expected 2 joints x samples 3 = 6'):
        read_feedforward(msg)
    with pytest.raises(CodecError, match=r'shape \(3,\), expected \(2, N\)'):
        feedforward_msg(F, Feedforward(4, du[0], joint_names=('gx', 'gy')))
    msg = feedforward_msg(F, Feedforward(4, du, joint_names=('gx', 'gy')))
    msg.joint_names = ['gx', 'gx']
    with pytest.raises(CodecError, match='twice'):
        read_feedforward(msg)


def test_trial_start_and_phases():
    msg = trial_start_msg(F, TrialStart(2, 7, 1000, PHASE_ILC))
    assert read_trial_start(msg, None) == TrialStart(2, 7, 1000, PHASE_ILC)
    assert [phase_name(p) for p in (PHASE_PD, PHASE_LFFC, PHASE_ILC)] == ['pd', 'lffc', 'ilc']
    with pytest.raises(CodecError, match='phase'):
        trial_start_msg(F, TrialStart(2, 7, 1000, 7))


def test_lffc_parameters_round_trip():
    msg = lffc_parameters_msg(F, 1, 100, (0.05, 0.5, 0.1, -0.3))
    assert (msg.trial, msg.sample, msg.joint_names) == (1, 100, ['slider'])
    np.testing.assert_array_equal(lffc_parameter_values(msg), [[0.05, 0.5, 0.1, -0.3]])
    two = [[0.05, 0.5, 0.1, -0.3], [0.2, 0.6, 0.0, 0.1]]
    msg = lffc_parameters_msg(F, 1, 100, two, ['gx', 'gy'])
    np.testing.assert_array_equal(msg.b_m, [0.5, 0.6])
    np.testing.assert_array_equal(lffc_parameter_values(msg), two)
    msg.c_m = msg.c_m[:1]
    with pytest.raises(CodecError, match='one per joint'):
        lffc_parameter_values(msg)
    with pytest.raises(CodecError, match=r'expected \(2, 4\)'):
        lffc_parameters_msg(F, 1, 100, two[0], ['gx', 'gy'])


def test_counters_become_the_published_health():
    c = LockstepCounters()
    assert c.valid and c.clean and c.health() == Health()
    c.dup, c.stale = 1, 2
    assert c.health() == Health(True, 0, 1, 2, 0) and not c.health().clean
    c = LockstepCounters(lost=2)
    assert not c.valid and not c.health().valid
    assert not LockstepCounters(bad=1, conflicts=1).health().valid
    assert LockstepCounters(bad=5).health().valid   # bad states are not integrated: valid
