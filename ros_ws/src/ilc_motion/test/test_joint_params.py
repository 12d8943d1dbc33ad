"""Per-joint parameters (``<joint>.<name>``) and ``joint_names``: declared on a node
and checked without one (ilc_motion_common.params).
"""
import pytest

from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, ParamSpec,
                                      declare_parameters, joint_names_problems,
                                      joint_values, value_problems)

SPECS = (
    JOINT_NAMES_SPEC,
    ParamSpec('mass_kg', 0.3, 'mass [kg]', 1e-9, 1e9, per_joint=True),
    ParamSpec('model', 'rigid', 'model', choices=('rigid', 'flexible'), per_joint=True),
    ParamSpec('dt_s', 0.001, 'sample time [s]', 1e-6, 1.0),
)


def test_joint_names_must_be_distinct_names():
    assert joint_names_problems(['x', 'y']) == []
    assert joint_names_problems([]) != []
    assert joint_names_problems(['x', 'x']) != []
    assert joint_names_problems(['x.y']) != []
    assert joint_names_problems('x') != []


def test_value_problems_knows_per_joint_names():
    good = {'joint_names': ['x', 'y'], 'x': {'mass_kg': 1.2}, 'y.model': 'flexible'}
    assert value_problems(SPECS, good) == []
    # a joint that is not in joint_names, a parameter that is not per joint, a bad value
    problems = value_problems(SPECS, {'joint_names': ['x', 'y'], 'z.mass_kg': 1.0,
                                      'x.dt_s': 0.002, 'y.mass_kg': -1.0})
    assert len(problems) == 3
    assert problems[0].startswith('z.mass_kg') and "'z' is not in joint_names" in problems[0]
    assert problems[1].startswith('x.dt_s') and 'not set per joint' in problems[1]
    assert problems[2].startswith('y.mass_kg') and 'out of range' in problems[2]
    # joint_names from elsewhere (the experiment's shared: section) or the default
    assert value_problems(SPECS, {'x.mass_kg': 1.0}, joint_names=['x']) == []
    assert value_problems(SPECS, {'x.mass_kg': 1.0}) != []
    assert value_problems(SPECS, {'slider.mass_kg': 1.0}) == []


def test_joint_values_take_the_joint_override():
    values = {'joint_names': ['x', 'y'], 'mass_kg': 0.3, 'x.mass_kg': 1.2, 'y.mass_kg': 0.3}
    assert joint_values(values, 'x')['mass_kg'] == 1.2
    assert joint_values(values, 'y')['mass_kg'] == 0.3
    assert 'x.mass_kg' not in joint_values(values, 'x')


@pytest.fixture
def make_node(make_in_context):
    from rclpy.node import Node

    def node(**kwargs):
        return Node('joint_params_test', **kwargs)
    return lambda **overrides: make_in_context(node, **overrides)


def test_declared_per_joint_with_the_plain_value_as_default(make_node):
    node = make_node(**{'joint_names': ['x', 'y'], 'mass_kg': 0.5, 'x.mass_kg': 1.2})
    values = declare_parameters(node, SPECS)
    assert joint_values(values, 'x')['mass_kg'] == 1.2
    assert joint_values(values, 'y')['mass_kg'] == 0.5
    assert node.get_parameter('y.model').value == 'rigid'


def test_declare_refuses_unknown_joint_and_bad_values(make_node):
    node = make_node(**{'joint_names': ['x'], 'z.mass_kg': 1.0, 'x.model': 'elastic'})
    with pytest.raises(ParameterError) as info:
        declare_parameters(node, SPECS)
    text = str(info.value)
    assert "x.model = 'elastic' is not one of" in text
    assert 'unknown parameter(s): z.mass_kg' in text


def test_declare_refuses_repeated_joint(make_node):
    node = make_node(joint_names=['x', 'x'])
    with pytest.raises(ParameterError, match='named twice'):
        declare_parameters(node, SPECS)


def test_an_empty_list_default_is_a_double_array(make_node):
    specs = (ParamSpec('coupling', [], 'matrix, row-major'),)
    assert declare_parameters(make_node(), specs) == {'coupling': []}
    assert declare_parameters(make_node(coupling=[0.0, 0.5]), specs) == {'coupling': [0.0, 0.5]}
    assert declare_parameters(make_node(coupling=[0, 1]), specs) == {'coupling': [0.0, 1.0]}
    # a params file's 'coupling: []' reaches the node as a parameter without a value
    assert declare_parameters(make_node(coupling=None), specs) == {'coupling': []}
    with pytest.raises(ParameterError, match=r"coupling = 'x' has type string, expected a "
                                             r'list of numbers'):
        declare_parameters(make_node(coupling='x'), specs)
