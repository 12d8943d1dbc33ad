"""trajectory_server: builds the trial's reference once and publishes it latched.

Thin adapter over :mod:`trajectory_server.profiles`. Topic ``reference``
(trajectory_msgs/JointTrajectory, reliable + transient_local, depth 1):
joint ``slider``; point n holds r [m], ṙ [m/s], r̈ [m/s²] at time_from_start n·dt.
A bad profile (e.g. an unreadable or malformed CSV) is a configuration error:
logged, exit code 1.
"""
from __future__ import annotations

import sys

from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ilc_motion_common import qos, topics
from ilc_motion_common.executors import run_node
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC, load_node_key
from ilc_motion_common.params import ParameterError, ParamSpec, declare_parameters
from ilc_motion_common.sampling import DEFAULT_DT_S
from ilc_motion_common.reference_msg import ReferenceMessageError, reference_to_msg
from trajectory_server.profiles import (DEFAULT_FADE_IN_S, Reference, csv_profile,
                                        printer_profile, sinusoid_profile,
                                        start_from_rest_problems)

#: Parameters of trajectory_server: the one home of their defaults
#: (config/trajectory_server.yaml is a template that sets nothing).
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('profile', 'printer', "reference profile: 'printer' (back-and-forth "
              "quintic moves with dwells), 'sinusoid' or 'csv'",
              choices=('printer', 'sinusoid', 'csv')),
    ParamSpec('dt_s', DEFAULT_DT_S, "sample time dt [s] (must equal the plant's)", 1e-6, 1.0),
    ParamSpec('duration_s', 10.0, "trial duration [s] ('printer', 'sinusoid')", 1e-6, 1e6),
    ParamSpec('stroke_m', 0.1, "'printer': move length [m] (negative = towards home)",
              -10.0, 10.0),
    ParamSpec('move_time_s', 0.2, "'printer': duration of one move [s]", 1e-6, 1e6),
    ParamSpec('dwell_s', 0.5, "'printer': dwell before and after every move [s]", 0.0, 1e6),
    ParamSpec('start_m', 0.0, "'printer': start position [m]", -10.0, 10.0),
    ParamSpec('amplitude_m', 0.05, "'sinusoid': amplitude A [m]", -10.0, 10.0),
    ParamSpec('frequency_hz', 1.0, "'sinusoid': frequency f [Hz]", 0.0, 1e6),
    ParamSpec('offset_m', 0.0, "'sinusoid': offset [m]", -10.0, 10.0),
    ParamSpec('fade_in_s', DEFAULT_FADE_IN_S, "'sinusoid': fade-in from rest at offset_m over "
              "the first fade_in_s [s] (minimum-jerk window; 0 = none: the sinusoid starts "
              "at full velocity and the start error is unlearnable)", 0.0, 1e6),
    ParamSpec('csv_path', '', "'csv': file with a header row and columns "
              't,position[,velocity[,acceleration]] (s, m, m/s, m/s²); its time step '
              'must equal dt_s'),
    KEY_PARAM_SPEC,
)


def build_reference(p: dict) -> Reference:
    """The reference from declared parameter values (ValueError on a bad profile)."""
    profile = p['profile']
    if profile == 'printer':
        return printer_profile(p['dt_s'], p['duration_s'], p['stroke_m'], p['move_time_s'],
                               p['dwell_s'], p['start_m'])
    if profile == 'sinusoid':
        return sinusoid_profile(p['dt_s'], p['duration_s'], p['amplitude_m'],
                                p['frequency_hz'], p['offset_m'], p['fade_in_s'])
    if not p['csv_path']:
        raise ValueError("profile 'csv' needs the parameter csv_path")
    return csv_profile(p['csv_path'], p['dt_s'])


def start_warnings(profile: str, ref: Reference) -> list[str]:
    """Warnings for a reference that does not start at rest (ṙ(0), r̈(0) ≠ 0). The
    plant starts every trial at rest; its start position is slider_sim's
    initial_position_m, which this node does not know: the orchestrator compares it
    with r(0).
    """
    hint = ' (set fade_in_s > 0)' if profile == 'sinusoid' else ''
    return [f"reference '{profile}' does not start at rest: {problem}; the error at the "
            f'start cannot be learned{hint}'
            for problem in start_from_rest_problems(float(ref.position[0]),
                                                    float(ref.velocity[0]),
                                                    float(ref.acceleration[0]))]


class TrajectoryServerNode(Node):
    """Publishes the reference once, latched (late subscribers get it too)."""

    def __init__(self) -> None:
        super().__init__('trajectory_server')
        p = declare_parameters(self, PARAMETERS)
        key = load_node_key(self, p[KEY_PARAM_SPEC.name])
        try:
            ref = build_reference(p)
            if ref.n < 2:
                raise ValueError(f'the reference needs at least 2 samples, got {ref.n}')
            self._msg = reference_to_msg(ref.dt, ref.position, ref.velocity, ref.acceleration,
                                         key)
        except (ValueError, ReferenceMessageError) as exc:
            raise ParameterError([f'profile {p["profile"]!r}: {exc}'],
                                 self.get_fully_qualified_name()) from None
        self._pub = self.create_publisher(JointTrajectory, topics.REFERENCE, qos.LATCHED)
        self._pub.publish(self._msg)
        for warning in start_warnings(p['profile'], ref):
            self.get_logger().warn(warning)
        self.get_logger().info(
            f"published reference '{p['profile']}': {ref.n} samples, dt {ref.dt} s, "
            f'position {float(ref.position.min()):.4g} .. {float(ref.position.max()):.4g} m')


def main(args: list[str] | None = None) -> int:
    """Run trajectory_server; exit code 1 on a bad configuration."""
    return run_node(TrajectoryServerNode, 'trajectory_server', args)


if __name__ == '__main__':
    sys.exit(main())
