"""slider_sim's parameters (:data:`PARAMETERS`, the one home of their defaults) and the
simulator they describe (:func:`build_simulation`, one
:class:`ilc_model.simulation.SliderSimulation` per joint, coupled by
``force_coupling``). No rclpy: the experiment tools read it too.
"""
from __future__ import annotations

import math
from typing import Any

from ilc_model.disturbance import Disturbance, VaryingDisturbance
from ilc_model.multi_axis import MultiAxisSimulation, coupling_problems
from ilc_model.simulation import SliderSimulation
from ilc_model.slider import FlexibleParams, LinearFrictionPlant, RigidParams
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC
from ilc_motion_common.limits import DEFAULT_CURRENT_LIMIT_A
from ilc_motion_common.params import JOINT_NAMES_SPEC, ParamSpec, joint_values
from ilc_motion_common.sampling import DEFAULT_DT_S

__all__ = ['PARAMETERS', 'build_simulation', 'build_axis']

_BIG = 1e9  # generous upper bound of physical parameters

_VARYING = VaryingDisturbance()  # the non-repeating disturbances' defaults (all off)

#: Parameters of slider_sim: the one home of their defaults (config/slider_sim.yaml is a
#: template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    JOINT_NAMES_SPEC,
    ParamSpec('model', 'rigid', "plant model: 'rigid' (paper eq. 4) or 'flexible' "
              '(motor, belt, slider and frame, Table 1)', choices=('rigid', 'flexible'),
              per_joint=True),
    ParamSpec('dt_s', DEFAULT_DT_S, 'sample time dt [s]', 1e-6, 1.0),
    ParamSpec('substeps', 10, 'integration substeps per sample (ZOH, Coulomb held)', 1, 1000),
    ParamSpec('mass_kg', 0.3, 'slider mass m [kg]', 1e-9, _BIG, per_joint=True),
    ParamSpec('motor_constant_n_per_a', 5.7, 'motor constant km [N/A]', 1e-9, _BIG, per_joint=True),
    ParamSpec('viscous_friction_ns_per_m', 3.0, 'viscous friction d [N·s/m]', 0.0, _BIG,
              per_joint=True),
    ParamSpec('coulomb_friction_n', 0.5, 'Coulomb friction level dc [N]', 0.0, _BIG,
              per_joint=True),
    ParamSpec('coulomb_slope_s_per_m', 1000.0, 'slope of dc·tanh(slope·v) [s/m]', 1e-9, _BIG,
              per_joint=True),
    ParamSpec('motor_mass_kg', 1e-5, 'flexible model: motor inertia as a mass [kg]',
              1e-12, _BIG, per_joint=True),
    ParamSpec('belt_stiffness_n_per_m', 80e3, 'flexible model: belt stiffness [N/m]',
              1e-9, _BIG, per_joint=True),
    ParamSpec('belt_damping_ns_per_m', 1.0, 'flexible model: belt damping [N·s/m]', 0.0, _BIG,
              per_joint=True),
    ParamSpec('frame_mass_kg', 0.8, 'flexible model: frame mass [kg]', 1e-9, _BIG, per_joint=True),
    ParamSpec('frame_stiffness_n_per_m', 6e3, 'flexible model: frame-to-ground stiffness '
              '[N/m]', 1e-9, _BIG, per_joint=True),
    ParamSpec('frame_damping_ns_per_m', 6.0, 'flexible model: frame-to-ground damping '
              '[N·s/m]', 0.0, _BIG, per_joint=True),
    ParamSpec('disturbance_force_n', 2.0, 'repeating step force on the slider [N] '
              '(0 = none)', -_BIG, _BIG, per_joint=True),
    ParamSpec('disturbance_start_s', 8.0, 'trial time the step force starts [s]', 0.0, _BIG,
              per_joint=True),
    ParamSpec('disturbance_force_spread_n', _VARYING.force_spread_n,
              'non-repeating step: trial k draws the '
              'step size disturbance_force_n + U(-spread, +spread) [N] (0 = repeating)',
              0.0, _BIG, per_joint=True),
    ParamSpec('disturbance_start_spread_s', _VARYING.start_spread_s,
              'non-repeating step: trial k draws the '
              'start disturbance_start_s + U(-spread, +spread) [s], spread <= '
              'disturbance_start_s (0 = repeating)', 0.0, _BIG, per_joint=True),
    ParamSpec('disturbance_noise_std_n', _VARYING.noise_std_n,
              'band-limited random force on the slider, '
              'standard deviation [N], new per trial (0 = none)', 0.0, _BIG, per_joint=True),
    ParamSpec('disturbance_noise_bandwidth_hz', _VARYING.noise_bandwidth_hz,
              'band-limited random force: '
              'Butterworth low-pass -3 dB cutoff [Hz], below 0.5/dt_s', 1e-6, 1e9,
              per_joint=True),
    ParamSpec('disturbance_noise_order', _VARYING.noise_order,
              'band-limited random force: Butterworth order',
              1, 8, per_joint=True),
    ParamSpec('disturbance_seed', _VARYING.seed,
              'seed of the non-repeating disturbances; trial k uses '
              '(disturbance_seed, k), joint j > 0 (disturbance_seed, k, ·, j)', 0, 2**31 - 1,
              per_joint=True),
    ParamSpec('noise_std_m', 0.0, 'position measurement noise, standard deviation [m]',
              0.0, 1.0, per_joint=True),
    ParamSpec('noise_seed', 0, 'noise RNG seed; trial k uses (noise_seed, k), joint j > 0 '
              '(noise_seed, k, 0, j)', 0, 2**31 - 1, per_joint=True),
    ParamSpec('current_limit_a', DEFAULT_CURRENT_LIMIT_A, 'motor current saturation '
              '|i| <= limit [A] (0 = none; a real drive always has one)', 0.0, _BIG,
              per_joint=True),
    ParamSpec('initial_position_m', 0.0, 'slider position at rest at each trial start [m]',
              -_BIG, _BIG, per_joint=True),
    ParamSpec('first_state_resend_s', 0.2, 'resend state 0 after this long without '
              'command 0 [s]', 0.001, 60.0),
    ParamSpec('max_first_state_resends', 100, 'give up resending state 0 after this many '
              'resends (error logged)', 1, 1_000_000),
    ParamSpec('stall_resend_s', 0.5, 'resend the current state n > 0 when its command has '
              'not come for this long [s] (a stalled lockstep exchange)', 0.001, 60.0),
    ParamSpec('clock_mode', 'lockstep', "'lockstep': integrate sample n when command n "
              "arrives; 'wall_clock': one sample every dt of real time on the held "
              'command, commands counted on time / late / missing',
              choices=('lockstep', 'wall_clock')),
    ParamSpec('timing_grace_s', 0.1, 'wall_clock: after sample N was due, commands still '
              'count as late this long before the rest count as missing [s]', 0.0, 60.0),
    ParamSpec('publish_clock', True, 'publish clock (sim time = state stamp) with every state'),
    ParamSpec('force_coupling', [], "n×n row-major fractions: entry (i, j) of joint j's "
              'motor force km·i (after its current limit) acts on joint i, held over the '
              'sample; zero diagonal ([] = no coupling; e.g. an XY gantry out of square by '
              'θ: [0.0, sin θ, sin θ, 0.0])'),
    KEY_PARAM_SPEC,
)


def build_simulation(p: dict[str, Any]) -> MultiAxisSimulation:
    """The simulator of every joint in ``p['joint_names']`` (default: the one joint
    ``slider``) from declared parameter values (joint j's from
    ``params.joint_values(p, j)``) and ``force_coupling``; ValueError on bad physics,
    naming the joint when there are several.
    """
    names = list(p.get(JOINT_NAMES_SPEC.name, JOINT_NAMES_SPEC.default))
    coupling = p.get('force_coupling', [])
    if coupling:
        problems = coupling_problems(coupling, len(names))
        if problems:
            raise ValueError(f'{problems[0]}; joint_names {names}')
    axes = []
    for j, name in enumerate(names):
        try:
            axes.append(build_axis(joint_values(p, name), j))
        except ValueError as exc:
            raise ValueError(f'joint {name!r}: {exc}' if len(names) > 1 else str(exc)) from None
    return MultiAxisSimulation(axes, names, coupling or None)


def build_axis(p: dict[str, Any], joint_index: int = 0) -> SliderSimulation:
    """One joint's simulator from its parameter values (plain names; ValueError on bad
    physics); ``joint_index`` as in :class:`ilc_model.simulation.SliderSimulation`.
    """
    rigid = RigidParams(p['mass_kg'], p['motor_constant_n_per_a'],
                        p['viscous_friction_ns_per_m'], p['coulomb_friction_n'],
                        p['coulomb_slope_s_per_m'])
    if p['model'] == 'flexible':
        flex = FlexibleParams(p['motor_mass_kg'], p['belt_stiffness_n_per_m'],
                              p['belt_damping_ns_per_m'], p['frame_mass_kg'],
                              p['frame_stiffness_n_per_m'], p['frame_damping_ns_per_m'])
        plant = LinearFrictionPlant.flexible(rigid, flex)
    else:
        plant = LinearFrictionPlant.rigid(rigid)
    limit = p['current_limit_a'] if p['current_limit_a'] > 0.0 else math.inf
    try:
        varying = VaryingDisturbance(
            p['disturbance_force_spread_n'], p['disturbance_start_spread_s'],
            p['disturbance_noise_std_n'], p['disturbance_noise_bandwidth_hz'],
            p['disturbance_noise_order'], p['disturbance_seed'])
        disturbance = (Disturbance(p['disturbance_force_n'], p['disturbance_start_s'])
                       if p['disturbance_force_n'] != 0.0 or varying.random_step else None)
        return SliderSimulation(plant, p['dt_s'], p['substeps'], disturbance,
                                p['noise_std_m'], p['noise_seed'], limit,
                                p['initial_position_m'],
                                varying if varying.random_step or varying.band_limited
                                else None, joint_index)
    except ValueError as exc:  # name the node's parameters, not the dataclass fields
        raise ValueError(str(exc).replace('VaryingDisturbance.', 'disturbance_')) from None


def ready_text(p: dict[str, Any], sim: Any) -> str:
    """slider_sim's "ready" line: its mode, joints, model and settings (``p``: its
    parameters; ``sim``: the simulation :func:`build_simulation` made of them).
    """
    names = list(sim.joint_names)
    joints = ('' if len(names) == 1 and names == JOINT_NAMES_SPEC.default else
              f'joints {names}'
              + (', force coupling' if sim.force_coupling is not None else '')
              + ' (values per joint: ros2 param dump), ')
    return (f"ready: {p['clock_mode']}, {joints}{p['model']} model, dt {p['dt_s']} s, "
            f"{p['substeps']} substeps, "
            f"disturbance {p['disturbance_force_n']} N from {p['disturbance_start_s']} s, "
            f"noise {p['noise_std_m']} m, current limit "
            f"{p['current_limit_a'] or 'none'} A")
