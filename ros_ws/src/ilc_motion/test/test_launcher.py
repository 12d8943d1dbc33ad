"""Executable resolution as `ros2 run` does it, domain leases, environment."""
import os
import stat

import pytest

from ilc_motion.launcher import (DomainLease, LaunchError, NodeSpec, executable_path,
                                 package_prefix, ros_environment, run_command)


def _fake_prefix(root, package, executable):
    marker = root / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
    marker.parent.mkdir(parents=True)
    marker.touch()
    exe = root / 'lib' / package / executable
    exe.parent.mkdir(parents=True)
    exe.write_text('#!/bin/sh\n')
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def test_resolves_first_prefix_with_the_package_marker(tmp_path):
    first, second = tmp_path / 'a', tmp_path / 'b'
    (first / 'share').mkdir(parents=True)  # no marker: skipped
    exe = _fake_prefix(second, 'demo_pkg', 'talker')
    search = os.pathsep.join([str(first), str(second)])
    assert package_prefix('demo_pkg', search) == second
    assert executable_path('demo_pkg', 'talker', search) == exe


def test_unknown_package_and_executable_give_clear_errors(tmp_path):
    _fake_prefix(tmp_path, 'demo_pkg', 'talker')
    with pytest.raises(LaunchError, match="package 'nope' not found"):
        package_prefix('nope', str(tmp_path))
    with pytest.raises(LaunchError, match="no executable 'listener'"):
        executable_path('demo_pkg', 'listener', str(tmp_path))


def test_run_command_passes_ros_args(tmp_path, monkeypatch):
    exe = _fake_prefix(tmp_path, 'demo_pkg', 'talker')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    argv = run_command('demo_pkg', 'talker', ['-r', '__node:=x'], use_ros2_cli=False)
    assert argv == [str(exe), '--ros-args', '-r', '__node:=x']


def test_node_spec_writes_overrides_file(tmp_path):
    spec = NodeSpec('demo_pkg', 'talker', 'talker_1', parameters={'gain': 2.5})
    args = spec.ros_args(tmp_path)
    assert args[:2] == ['-r', '__node:=talker_1']
    overrides = tmp_path / 'talker_1.overrides.yaml'
    assert ['--params-file', str(overrides)] == args[2:4]
    assert 'gain: 2.5' in overrides.read_text()


def test_domain_leases_are_exclusive():
    with DomainLease() as first:
        with pytest.raises(LaunchError, match='no free'):
            DomainLease(first.domain_id)
        with DomainLease() as second:
            assert second.domain_id != first.domain_id
    with DomainLease(first.domain_id) as again:  # released: free again
        assert again.domain_id == first.domain_id


def test_domain_id_range_is_checked():
    with pytest.raises(LaunchError, match='out of range'):
        DomainLease(102)


def test_environment_keeps_discovery_local():
    env = ros_environment(17, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                    'ROS_STATIC_PEERS': '10.0.0.2'})
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in env
