"""The rclpy side of the codec with two joints: TrialData and Feedforward built with
the rclpy classes (float64[] as array.array) read back as (n_joints, N); the
``/diagnostics`` status of a two-joint trial names every joint.
"""
import numpy as np

from ilc_motion_common.array_codec import (TRIAL_SIGNALS, Health, read_feedforward,
                                           read_trial_data)
from ilc_motion_common.messages import (feedforward_message, lockstep_diagnostics,
                                        trial_data_message)

JOINTS = ('gantry_x', 'gantry_y')


def test_two_joint_messages_of_the_rclpy_classes_round_trip():
    n = 5
    signals = {name: np.vstack([np.arange(n) + i, -np.arange(n) - i])
               for i, name in enumerate(TRIAL_SIGNALS)}
    signals['t'] = np.arange(n) * 1e-3
    msg = trial_data_message(3, signals, joint_names=JOINTS)
    assert list(msg.joint_names) == list(JOINTS) and len(msg.signals) == 1 + 2 * 7
    trial = read_trial_data(msg)
    assert trial.joint_names == JOINTS and trial.dt_s == 1e-3
    for name, values in signals.items():
        np.testing.assert_array_equal(trial.signals[name], values)
    du = np.vstack([np.linspace(0, 1, n), np.linspace(1, 0, n)])
    ff = read_feedforward(feedforward_message(4, du, joint_names=JOINTS, law='pd_type'))
    assert ff.joint_names == JOINTS and ff.law == 'pd_type'
    np.testing.assert_array_equal(ff.values, du)


def test_diagnostics_give_max_abs_error_per_joint_only_with_several_joints():
    one = lockstep_diagnostics(2, 2, Health(), 1e-3, hardware_id='slider',
                               max_abs_error_per_joint_m={'slider': 1e-3})
    (status,) = one.status
    assert status.hardware_id == 'slider'
    assert [kv.key for kv in status.values] == ['trial', 'phase', 'valid', 'lost',
                                                'duplicates', 'stale', 'bad',
                                                'max_abs_error_m']
    two = lockstep_diagnostics(2, 2, Health(), 3e-3, hardware_id=','.join(JOINTS),
                               max_abs_error_per_joint_m={'gantry_x': 1e-3, 'gantry_y': 3e-3})
    (status,) = two.status
    values = {kv.key: kv.value for kv in status.values}
    assert status.hardware_id == 'gantry_x,gantry_y'
    assert (values['max_abs_error_m'], values['max_abs_error_m.gantry_x'],
            values['max_abs_error_m.gantry_y']) == ('3.000000e-03', '1.000000e-03',
                                                    '3.000000e-03')
