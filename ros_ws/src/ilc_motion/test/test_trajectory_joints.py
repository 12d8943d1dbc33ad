"""trajectory_server with several joints: per-joint profiles on one time grid, the
per-joint start delay, and the default reference unchanged.
"""
import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion_common.params import spec_defaults, value_problems  # noqa: E402
from ilc_motion_common.reference_msg import reference_from_msg, reference_to_msg  # noqa: E402
from trajectory_server.profiles import delayed, printer_profile, sinusoid_profile  # noqa: E402
from trajectory_server.trajectory_server_node import (PARAMETERS,  # noqa: E402
                                                      build_joint_references)

DEFAULTS = spec_defaults(PARAMETERS)
GANTRY = {**DEFAULTS, 'joint_names': ['gantry_x', 'gantry_y'], 'gantry_y.stroke_m': 0.05,
          'gantry_y.start_delay_s': 0.25}


def test_default_reference_is_the_printer_profile_bit_for_bit():
    ref, joints = build_joint_references(dict(DEFAULTS))
    old = printer_profile()
    assert ref.joint_names == ('slider',) and ref.position.shape == (1, old.n)
    for field in ('position', 'velocity', 'acceleration'):
        np.testing.assert_array_equal(getattr(ref, field)[0], getattr(old, field))
    assert joints['slider'] is not None
    assert reference_to_msg(ref.dt, ref.position, ref.velocity, ref.acceleration, None,
                            ref.joint_names) == reference_to_msg(old.dt, old.position,
                                                                 old.velocity,
                                                                 old.acceleration)


def test_gantry_y_moves_half_the_stroke_a_quarter_second_later():
    ref, _ = build_joint_references(dict(GANTRY))
    assert ref.joint_names == ('gantry_x', 'gantry_y') and ref.position.shape == (2, 10_000)
    np.testing.assert_array_equal(ref.position[0], printer_profile().position)
    later = printer_profile(duration_s=9.75, stroke_m=0.05)
    assert np.all(ref.position[1, :250] == 0.0) and np.all(ref.velocity[1, :250] == 0.0)
    np.testing.assert_array_equal(ref.position[1, 250:], later.position)
    np.testing.assert_array_equal(ref.acceleration[1, 250:], later.acceleration)
    # the first move of Y starts 0.25 s after X's (dwell 0.5 s, then the move)
    first_move = [int(np.flatnonzero(v)[0]) for v in ref.velocity]
    assert first_move[1] - first_move[0] == 250
    assert float(ref.position[1].max()) == pytest.approx(0.05)


def test_per_joint_profiles_may_differ():
    p = {**GANTRY, 'gantry_y.profile': 'sinusoid', 'gantry_y.start_delay_s': 0.0,
         'gantry_y.amplitude_m': 0.02}
    ref, _ = build_joint_references(p)
    np.testing.assert_array_equal(ref.position[1], sinusoid_profile(1e-3, 10.0, 0.02,
                                                                     1.0).position)


def test_delayed_refusals():
    with pytest.raises(ValueError, match='not a whole number of samples'):
        delayed(printer_profile(duration_s=1.0), 0.0005)
    with pytest.raises(ValueError, match='needs a profile that starts at rest'):
        delayed(sinusoid_profile(1e-3, 1.0, 0.05, 1.0, fade_in_s=0.0), 0.1)
    ref = printer_profile(duration_s=1.0)
    assert delayed(ref, 0.0) is ref


def test_bad_joint_profiles_are_refused_naming_the_joint(tmp_path):
    with pytest.raises(ValueError, match=r"joint 'gantry_y' \(profile 'printer'\): "
                                         r'start_delay_s = 10.0 s leaves nothing'):
        build_joint_references({**GANTRY, 'gantry_y.start_delay_s': 10.0})
    with pytest.raises(ValueError, match=r"joint 'gantry_y' \(profile 'sinusoid'\): "
                                         'start_delay_s = 0.25 s needs a profile that starts'):
        build_joint_references({**GANTRY, 'gantry_y.profile': 'sinusoid',
                                'gantry_y.fade_in_s': 0.0})
    csv = tmp_path / 'short.csv'
    csv.write_text('t,position\n' + ''.join(f'{n * 1e-3:.3f},0.0\n' for n in range(500)))
    with pytest.raises(ValueError, match=r"different sample counts \{'gantry_x': 10000, "
                                         r"'gantry_y': 500\}"):
        build_joint_references({**GANTRY, 'gantry_y.profile': 'csv',
                                'gantry_y.csv_path': str(csv), 'gantry_y.start_delay_s': 0.0})


def test_time_grid_is_common_and_profiles_per_joint():
    assert value_problems(PARAMETERS, {'joint_names': ['gantry_x', 'gantry_y'],
                                       'gantry_y': {'stroke_m': 0.05,
                                                    'start_delay_s': 0.25}}) == []
    problems = value_problems(PARAMETERS, {'joint_names': ['gantry_x', 'gantry_y'],
                                           'gantry_y.duration_s': 5.0, 'gantry_y.dt_s': 2e-3})
    assert len(problems) == 2 and all('not set per joint' in p for p in problems)


def test_node_publishes_both_joints(make_in_context):
    from trajectory_server.trajectory_server_node import TrajectoryServerNode
    node = make_in_context(TrajectoryServerNode, **{
        'joint_names': ['gantry_x', 'gantry_y'], 'duration_s': 2.0,
        'gantry_y.stroke_m': 0.05, 'gantry_y.start_delay_s': 0.25})
    ref = reference_from_msg(node._msg, None, ['gantry_x', 'gantry_y'])
    expected, _ = build_joint_references({**GANTRY, 'duration_s': 2.0})
    np.testing.assert_array_equal(ref.position, expected.position)
    np.testing.assert_array_equal(ref.acceleration, expected.acceleration)
