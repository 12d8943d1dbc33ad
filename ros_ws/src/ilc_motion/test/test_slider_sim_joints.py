"""slider_sim with several joints: per-joint parameters, force_coupling and their
refusals (build_simulation without a node; SliderSimNode's declaration in-process).
"""
import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion_common.params import ParameterError, spec_defaults, value_problems  # noqa: E402
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from slider_sim.sim_params import PARAMETERS, build_simulation  # noqa: E402

DEFAULTS = spec_defaults(PARAMETERS)
NOT_PER_JOINT = {'joint_names', 'dt_s', 'substeps', 'first_state_resend_s',
                 'max_first_state_resends', 'stall_resend_s', 'clock_mode', 'timing_grace_s',
                 'publish_clock', 'force_coupling', 'graph_key_file'}


def test_physics_noise_disturbance_limits_are_per_joint_and_timing_is_not():
    per_joint = {s.name for s in PARAMETERS if s.per_joint}
    assert per_joint == {s.name for s in PARAMETERS} - NOT_PER_JOINT


def test_default_is_the_one_slider_joint():
    sim = build_simulation(dict(DEFAULTS))
    assert sim.joint_names == ('slider',) and sim.force_coupling is None
    assert isinstance(sim.joints[0], SliderSimulation)


def test_two_joints_take_their_own_values():
    p = {**DEFAULTS, 'joint_names': ['gantry_x', 'gantry_y'], 'coulomb_friction_n': 0.0,
         'gantry_y.mass_kg': 0.2, 'gantry_y.disturbance_force_n': 0.0,
         'gantry_x.initial_position_m': 0.01, 'force_coupling': [0.0, 0.02, 0.02, 0.0]}
    sim = build_simulation(p)
    assert sim.joint_names == ('gantry_x', 'gantry_y')
    x, y = sim.joints
    assert (x.joint_index, y.joint_index) == (0, 1)
    assert x.disturbance is not None and y.disturbance is None
    assert sim.measurement()[0].tolist() == [0.01, 0.0]
    np.testing.assert_array_equal(sim.force_coupling, [[0.0, 0.02], [0.02, 0.0]])
    # joint y is the rigid plant of mass 0.2 kg, pushed by its motor and 2 % of x's
    ref = SliderSimulation(LinearFrictionPlant.rigid(RigidParams(mass_kg=0.2,
                                                                 coulomb_friction_n=0.0)),
                           1e-3, disturbance=Disturbance(0.02 * 5.7 * 0.5, 0.0),
                           current_limit_a=DEFAULTS['current_limit_a'], joint_index=1)
    for _ in range(20):
        sim.step([0.5, -0.2])
        ref.step(-0.2)
    assert sim.measurement()[0][1] == ref.measurement()[0]


@pytest.mark.parametrize('coupling, text', [
    ([0.0, 0.1, 0.1], r'3 value\(s\).*2x2 matrix'),
    ([0.0, 0.1, 0.1, 0.5], r'entry \(1, 1\) = 0.5: the diagonal must be 0'),
    ([0.0, math.inf, 0.1, 0.0], 'non-finite'),
])
def test_bad_force_coupling_is_refused(coupling, text):
    p = {**DEFAULTS, 'joint_names': ['x', 'y'], 'force_coupling': coupling}
    with pytest.raises(ValueError, match=text):
        build_simulation(p)


def test_bad_physics_names_the_joint():
    p = {**DEFAULTS, 'joint_names': ['x', 'y'], 'y.disturbance_noise_std_n': 1.0,
         'y.disturbance_noise_bandwidth_hz': 600.0}
    with pytest.raises(ValueError, match=r"joint 'y': disturbance_noise_bandwidth_hz"):
        build_simulation(p)


def test_experiment_values_for_an_unknown_joint_are_refused():
    problems = value_problems(PARAMETERS, {'joint_names': ['x', 'y'], 'z': {'mass_kg': 1.0},
                                           'x.dt_s': 0.002, 'force_coupling': [0.0, 0.1]})
    assert any(p.startswith('z.mass_kg') and "'z' is not in joint_names" in p for p in problems)
    assert any(p.startswith('x.dt_s') and 'not set per joint' in p for p in problems)


@pytest.fixture
def make_sim_node(make_in_context):
    from slider_sim.slider_sim_node import SliderSimNode
    return lambda **overrides: make_in_context(SliderSimNode, **overrides)


def test_node_declares_per_joint_parameters(make_sim_node):
    node = make_sim_node(**{'joint_names': ['gantry_x', 'gantry_y'],
                            'gantry_y.mass_kg': 0.2, 'force_coupling': [0.0, 0.01, 0.01, 0.0]})
    assert node.get_parameter('gantry_x.mass_kg').value == 0.3
    assert node.get_parameter('gantry_y.mass_kg').value == 0.2
    assert list(node.get_parameter('force_coupling').value) == [0.0, 0.01, 0.01, 0.0]
    assert node._sim.joint_names == ('gantry_x', 'gantry_y')


@pytest.mark.parametrize('overrides, text', [
    ({'joint_names': ['x', 'y'], 'force_coupling': [0.0, 0.1]}, '2x2 matrix'),
    ({'joint_names': ['x', 'y'], 'force_coupling': [0.1, 0.1, 0.1, 0.0]},
     r'entry \(0, 0\) = 0.1: the diagonal must be 0'),
    ({'joint_names': ['x', 'y'], 'z.mass_kg': 1.0}, r'unknown parameter\(s\): z.mass_kg'),
    ({'joint_names': ['x', 'y'], 'y.mass_kg': -1.0}, r'y.mass_kg = -1.0 is out of range'),
    ({'force_coupling': ['a']}, 'expected a list of numbers'),
])
def test_node_refuses_bad_joint_parameters(make_sim_node, overrides, text):
    with pytest.raises(ParameterError, match=text):
        make_sim_node(**overrides)
