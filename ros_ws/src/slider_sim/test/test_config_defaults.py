"""The nodes' parameter declarations (ParamSpecs): well formed, described, the agreed defaults.

That no other file repeats them: test_one_default.py.
"""
from __future__ import annotations

import importlib

import pytest

pytest.importorskip('rclpy')  # the node modules import rclpy (no ROS graph needed)

from ilc_motion_common.params import ParamSpec  # noqa: E402

NODES = [
    ('slider_sim', 'slider_sim.sim_params', 'slider_sim'),
    ('trajectory_server', 'trajectory_server.trajectory_server_node', 'trajectory_server'),
    ('ilc_controller', 'ilc_controller.pd_controller_params', 'pd_controller'),
    ('ilc_controller', 'ilc_controller.ilc_learner_node', 'ilc_learner'),
]


@pytest.mark.parametrize('package, module, node', NODES, ids=[n[2] for n in NODES])
def test_spec_is_well_formed(package: str, module: str, node: str) -> None:
    spec = importlib.import_module(module).PARAMETERS
    assert all(isinstance(s, ParamSpec) for s in spec)
    assert len({s.name for s in spec}) == len(spec), 'duplicate parameter names'


@pytest.mark.parametrize('package, module, node', NODES, ids=[n[2] for n in NODES])
def test_every_parameter_has_a_description(package: str, module: str, node: str) -> None:
    for s in importlib.import_module(module).PARAMETERS:
        assert s.description.strip(), s.name


def test_brief_defaults() -> None:
    """The defaults the project agreed on (paper Table 1, DESIGN.md)."""
    from ilc_controller.ilc_learner_node import PARAMETERS as LEARNER
    from ilc_controller.pd_controller_params import PARAMETERS as PD
    from slider_sim.sim_params import PARAMETERS as SIM
    from trajectory_server.trajectory_server_node import PARAMETERS as TRAJ
    from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
    pd = {s.name: s.default for s in PD}
    assert pd['current_limit_a'] == DEFAULT_CURRENT_LIMIT_A == 10.0
    sim = {s.name: s.default for s in SIM}
    assert (sim['model'], sim['dt_s'], sim['substeps']) == ('rigid', 0.001, 10)
    assert (sim['disturbance_force_n'], sim['disturbance_start_s']) == (2.0, 8.0)
    assert (sim['noise_std_m'], sim['current_limit_a']) == (0.0, DEFAULT_CURRENT_LIMIT_A)
    assert (sim['mass_kg'], sim['motor_constant_n_per_a'], sim['viscous_friction_ns_per_m'],
            sim['coulomb_friction_n']) == (0.3, 5.7, 3.0, 0.5)
    assert (sim['belt_stiffness_n_per_m'], sim['frame_mass_kg'],
            sim['frame_stiffness_n_per_m'], sim['frame_damping_ns_per_m']) == (
                80e3, 0.8, 6e3, 6.0)
    pd = {s.name: s.default for s in PD}
    assert (pd['kp_a_per_m'], pd['kd_as_per_m']) == (207.8, 4.10)
    ilc = {s.name: s.default for s in LEARNER}
    assert (ilc['learning_signal'], ilc['kp'], ilc['kd_s'], ilc['lead_samples'],
            ilc['q_cutoff_hz'], ilc['storage_dir'], ilc['resume'], ilc['enabled']) == (
                'feedback', 1.0, 0.0128, 1, 0.0, '', True, True)
    traj = {s.name: s.default for s in TRAJ}
    assert (traj['profile'], traj['duration_s'], traj['dt_s']) == ('printer', 10.0, 0.001)


def test_spec_rejects_inconsistent_entries() -> None:
    with pytest.raises(ValueError, match='outside'):
        ParamSpec('x', 5.0, 'd', 0.0, 1.0)
    with pytest.raises(ValueError, match='not in'):
        ParamSpec('x', 'c', 'd', choices=('a', 'b'))
