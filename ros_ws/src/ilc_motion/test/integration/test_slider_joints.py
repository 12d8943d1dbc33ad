"""slider_sim with two joints on live topics: states of both joints as the numpy
MultiAxisSimulation predicts (per-joint mass, force coupling), commands with the wrong
motor names or effort count refused with the node alive, in lockstep and wall-clock
mode. Every wait is on an event with a deadline.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from ilc_motion.launcher import wait_until  # noqa: E402
from ilc_motion_common import topics  # noqa: E402
from ilc_motion_common.graph_guard import trial_start_msg  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_nodes import (DT_NS, SIM, Probe, exits_with_error, plant_under_probe,  # noqa: E402
                        spec)

NAMES = ['gantry_x', 'gantry_y']
MOTORS = [topics.motor_name(j) for j in NAMES]
PARAMS: dict[str, Any] = {'joint_names': NAMES, 'gantry_y': {'mass_kg': 0.2},
                          'disturbance_start_s': 0.01, 'force_coupling': [0.0, 0.02, 0.02, 0.0]}


@pytest.fixture
def probe(ros_node) -> Probe:
    return Probe(ros_node)


def command(n: int, currents: list[float], names: list[str] = MOTORS) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * DT_NS, 1_000_000_000)
    msg.name = list(names)
    msg.effort = [float(c) for c in currents]
    return msg


def simulation(**overrides: Any):
    """The MultiAxisSimulation slider_sim builds from PARAMS (nested values flattened)."""
    from ilc_motion_common.params import flat_parameters, spec_defaults
    from slider_sim.sim_params import PARAMETERS, build_simulation
    return build_simulation({**spec_defaults(PARAMETERS),
                             **flat_parameters({**PARAMS, **overrides})})


def currents(n: int) -> list[float]:
    return [0.8 * np.sin(0.2 * n), -0.5 + 0.02 * n]


def test_two_joints_move_as_the_numpy_simulator_and_bad_commands_are_refused(
        launch_node, probe: Probe) -> None:
    start, cmd, sim_proc = plant_under_probe(launch_node, probe, **PARAMS)
    start.publish(trial_start_msg(2, 0))
    n = 40
    for i in range(n):
        probe.wait_for(lambda i=i: probe.states(i), 10.0, f'state {i}')
        cmd.publish(command(i, currents(i)))
    probe.wait_for(lambda: probe.states(n), 10.0, f'state {n}')
    sim = simulation()
    sim.reset(2)
    for i in range(n + 1):
        (state,) = probe.states(i)[:1]
        assert list(state.name) == NAMES
        y, v = sim.measurement()
        assert list(state.position) == y.tolist() and list(state.velocity) == v.tolist()
        assert list(state.effort) == sim.last_force_n.tolist()
        if i < n:
            sim.step(currents(i))
    # the node applied the coupling and joint y's own mass: without them it would differ
    plain = simulation(force_coupling=[], gantry_y={'mass_kg': 0.3})
    plain.reset(2)
    for i in range(n):
        plain.step(currents(i))
    assert np.all(plain.measurement()[0] != sim.measurement()[0])

    # wrong motor names, wrong order, a missing joint: refused, the trial waits
    for names, efforts in ((['x_motor', 'y_motor'], [0.1, 0.1]),
                           (MOTORS[::-1], [0.1, 0.1]),
                           (MOTORS[:1], [0.1])):
        cmd.publish(command(n, efforts, names))
    wait_until(lambda: sim_proc.log_text().count('command names') >= 1
               and 'gantry_y_motor' in sim_proc.log_text(), 10.0,
               what='the refusal of the wrongly named commands')
    cmd.publish(command(n, [0.1]))                       # right names, one effort
    wait_until(lambda: 'command has 1 effort values, expected 2' in sim_proc.log_text(), 10.0,
               what='the refusal of a command with one effort for two joints')
    assert sim_proc.is_running()
    assert not probe.states(n + 1), 'a refused command must not advance the plant'
    cmd.publish(command(n, currents(n)))
    (after,) = probe.wait_for(lambda: probe.states(n + 1), 10.0, 'the state after a good command')
    sim.step(currents(n))
    assert list(after.position) == sim.measurement()[0].tolist()


def test_wall_clock_refuses_a_wrongly_named_command_0(launch_node, probe: Probe) -> None:
    """A refused command 0 neither starts the wall clock nor is held: the states are
    those of the good command 0 held over the whole trial.
    """
    start, cmd, sim_proc = plant_under_probe(launch_node, probe, clock_mode='wall_clock',
                                             first_state_resend_s=0.05, **PARAMS)
    n = 100
    start.publish(trial_start_msg(0, 1, n))
    probe.wait_for(lambda: probe.states(0), 10.0, 'state 0')
    cmd.publish(command(0, [5.0, 5.0], ['gantry_y_motor', 'gantry_x_motor']))
    wait_until(lambda: 'command names' in sim_proc.log_text(), 10.0,
               what='the refusal of command 0')
    held = [0.4, -0.2]
    cmd.publish(command(0, held))
    (last,) = probe.wait_for(lambda: probe.states(n)[:1], 10.0, f'state {n}')
    sim = simulation()
    sim.reset(0)
    for _ in range(n):
        sim.step(held)
    assert list(last.name) == NAMES
    assert list(last.position) == sim.measurement()[0].tolist()
    assert sim_proc.is_running()


@pytest.mark.parametrize('coupling, message', [
    ([0.0, 0.02, 0.02], 'force_coupling has 3 value(s)'),
    ([0.0, 0.02, 0.02, 0.1], 'force_coupling entry (1, 1) = 0.1: the diagonal must be 0'),
], ids=['shape', 'diagonal'])
def test_bad_force_coupling_exits_with_code_1(launch_node, coupling, message) -> None:
    exits_with_error(launch_node(spec(SIM, **{**PARAMS, 'force_coupling': coupling})), message)
