"""trajectory_server: builds the trial's reference once and publishes it latched.

Thin adapter over :mod:`trajectory_server.profiles`. Topic ``reference``
(trajectory_msgs/JointTrajectory, reliable + transient_local, depth 1):
``joint_names`` (default ``['slider']``); point n holds every joint's r [m], ṙ [m/s],
r̈ [m/s²] at time_from_start n·dt. Every profile parameter may be set per joint
(``<joint>.<name>``); ``dt_s`` and ``duration_s`` are common: all joints share one
time grid, and every joint's profile must have the same N. ``start_delay_s`` (per
joint) holds a joint at rest at its start for that long before its profile runs
(over ``duration_s`` − the delay), so that e.g. a gantry's Y axis moves after X.
A bad profile (e.g. an unreadable or malformed CSV) is a configuration error:
logged, exit code 1.
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ilc_motion_common import qos, topics
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC, load_node_key
from ilc_motion_common.params import (JOINT_NAMES_SPEC, ParameterError, ParamSpec,
                                      declare_parameters, joint_values)
from ilc_motion_common.sampling import DEFAULT_DT_S
from ilc_motion_common.reference_msg import (ReferenceArrays, ReferenceMessageError,
                                               reference_to_msg)
from trajectory_server.profiles import (DEFAULT_FADE_IN_S, Reference, csv_profile, delayed,
                                        printer_profile, sinusoid_profile,
                                        start_from_rest_problems)

#: Parameters of trajectory_server: the one home of their defaults
#: (config/trajectory_server.yaml is a template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    JOINT_NAMES_SPEC,
    ParamSpec('profile', 'printer', "reference profile: 'printer' (back-and-forth "
              "quintic moves with dwells), 'sinusoid' or 'csv'",
              choices=('printer', 'sinusoid', 'csv'), per_joint=True),
    ParamSpec('dt_s', DEFAULT_DT_S, "sample time dt [s] (must equal the plant's)", 1e-6, 1.0),
    ParamSpec('duration_s', 10.0, "trial duration [s] ('printer', 'sinusoid')", 1e-6, 1e6),
    ParamSpec('stroke_m', 0.1, "'printer': move length [m] (negative = towards home)",
              -10.0, 10.0, per_joint=True),
    ParamSpec('move_time_s', 0.2, "'printer': duration of one move [s]", 1e-6, 1e6, per_joint=True),
    ParamSpec('dwell_s', 0.5, "'printer': dwell before and after every move [s]", 0.0, 1e6,
              per_joint=True),
    ParamSpec('start_m', 0.0, "'printer': start position [m]", -10.0, 10.0, per_joint=True),
    ParamSpec('amplitude_m', 0.05, "'sinusoid': amplitude A [m]", -10.0, 10.0, per_joint=True),
    ParamSpec('frequency_hz', 1.0, "'sinusoid': frequency f [Hz]", 0.0, 1e6, per_joint=True),
    ParamSpec('offset_m', 0.0, "'sinusoid': offset [m]", -10.0, 10.0, per_joint=True),
    ParamSpec('fade_in_s', DEFAULT_FADE_IN_S, "'sinusoid': fade-in from rest at offset_m over "
              "the first fade_in_s [s] (minimum-jerk window; 0 = none: the sinusoid starts "
              "at full velocity and the start error is unlearnable)", 0.0, 1e6, per_joint=True),
    ParamSpec('csv_path', '', "'csv': file with a header row and columns "
              't,position[,velocity[,acceleration]] (s, m, m/s, m/s²); its time step '
              'must equal dt_s', per_joint=True),
    ParamSpec('start_delay_s', 0.0, 'the joint stays at rest at its start position this long '
              '[s], then its profile runs over duration_s minus the delay (csv: the file '
              'after the delay); a whole number of samples, the profile must start at rest',
              0.0, 1e6, per_joint=True),
    KEY_PARAM_SPEC,
)


def build_reference(p: dict) -> Reference:
    """One joint's reference from its declared parameter values (plain names, as
    ``params.joint_values`` gives them; ValueError on a bad profile).
    """
    delay = p.get('start_delay_s', 0.0)
    if delay == 0.0:
        return _profile(p, p['duration_s'])
    if delay >= p['duration_s']:
        raise ValueError(f"start_delay_s = {delay!r} s leaves nothing of duration_s = "
                         f"{p['duration_s']!r} s")
    return delayed(_profile(p, p['duration_s'] - delay), delay)


def _profile(p: dict, duration_s: float) -> Reference:
    profile = p['profile']
    if profile == 'printer':
        return printer_profile(p['dt_s'], duration_s, p['stroke_m'], p['move_time_s'],
                               p['dwell_s'], p['start_m'])
    if profile == 'sinusoid':
        return sinusoid_profile(p['dt_s'], duration_s, p['amplitude_m'],
                                p['frequency_hz'], p['offset_m'], p['fade_in_s'])
    if not p['csv_path']:
        raise ValueError("profile 'csv' needs the parameter csv_path")
    return csv_profile(p['csv_path'], p['dt_s'])


def build_joint_references(p: dict) -> tuple[ReferenceArrays, dict[str, Reference]]:
    """Every joint's reference (joint_names order) on the common grid, stacked as
    (n_joints, N) arrays, and the per-joint :class:`Reference` objects. ValueError
    naming the joint (when there are several) for a bad profile, or if the joints'
    sample counts differ.
    """
    names = list(p.get(JOINT_NAMES_SPEC.name, JOINT_NAMES_SPEC.default))
    refs: dict[str, Reference] = {}
    for name in names:
        values = joint_values(p, name)
        try:
            refs[name] = build_reference(values)
        except ValueError as exc:
            if len(names) == 1:
                raise
            raise ValueError(f"joint {name!r} (profile {values['profile']!r}): {exc}") from None
    counts = {name: ref.n for name, ref in refs.items()}
    if len(set(counts.values())) > 1:
        raise ValueError(f"the joints' profiles have different sample counts {counts}: every "
                         'joint must have the same N (dt_s and duration_s are common; a csv '
                         'profile must cover duration_s)')
    first = refs[names[0]]
    stacked = ReferenceArrays(first.dt, *(np.vstack([getattr(refs[j], f) for j in names])
                                          for f in ('position', 'velocity', 'acceleration')),
                              tuple(names))
    return stacked, refs


def start_warnings(profile: str, ref: Reference, joint: str = '') -> list[str]:
    """Warnings for a reference that does not start at rest (ṙ(0), r̈(0) ≠ 0). The
    plant starts every trial at rest; its start position is slider_sim's
    initial_position_m, which this node does not know: the orchestrator compares it
    with r(0). ``joint``: named in the warning (several joints).
    """
    hint = ' (set fade_in_s > 0)' if profile == 'sinusoid' else ''
    of = f' of joint {joint!r}' if joint else ''
    return [f"reference '{profile}'{of} does not start at rest: {problem}; the error at the "
            f'start cannot be learned{hint}'
            for problem in start_from_rest_problems(float(ref.position[0]),
                                                    float(ref.velocity[0]),
                                                    float(ref.acceleration[0]))]


class TrajectoryServerNode(Node):
    """Publishes the reference once, latched (late subscribers get it too)."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__('trajectory_server', **node_kwargs)
        p = declare_parameters(self, PARAMETERS)
        key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        try:
            ref, joints = build_joint_references(p)
            if ref.n < 2:
                raise ValueError(f'the reference needs at least 2 samples, got {ref.n}')
            self._msg = reference_to_msg(ref.dt, ref.position, ref.velocity, ref.acceleration,
                                         key, ref.joint_names)
        except (ValueError, ReferenceMessageError) as exc:
            names = p[JOINT_NAMES_SPEC.name]
            what = (f"profile {joint_values(p, names[0])['profile']!r}: " if len(names) == 1
                    else '')
            raise ParameterError([f'{what}{exc}'], self.get_fully_qualified_name()) from None
        self._pub = self.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
        self._pub.publish(self._msg)
        several = len(joints) > 1
        for name, joint_ref in joints.items():
            profile = joint_values(p, name)['profile']
            for warning in start_warnings(profile, joint_ref, name if several else ''):
                self.get_logger().warn(warning)
        ranges = ', '.join(
            (f'{name} ' if several else '') + f"'{joint_values(p, name)['profile']}' position "
            f'{float(r.position.min()):.4g} .. {float(r.position.max()):.4g} m'
            for name, r in joints.items())
        self.get_logger().info(f'published reference: {ref.n} samples, dt {ref.dt} s, {ranges}')


def main(args: list[str] | None = None) -> int:
    """Run trajectory_server; exit code 1 on a bad configuration."""
    return run_node(TrajectoryServerNode, 'trajectory_server', args)


if __name__ == '__main__':
    sys.exit(main())
