"""trajectory_server warns about a reference that does not start at rest (the
plant starts every trial at rest, so that start error is not learnable).
"""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')  # the node module imports rclpy (no ROS graph needed)

from ilc_motion_common.params import ParamSpec  # noqa: E402
from trajectory_server.trajectory_server_node import (PARAMETERS, build_reference,  # noqa: E402
                                                      start_warnings)


def _params(**changes) -> dict:
    p = {spec.name: spec.default for spec in PARAMETERS if isinstance(spec, ParamSpec)}
    p.update(changes)
    return p


def test_default_sinusoid_starts_at_rest_without_warning():
    ref = build_reference(_params(profile='sinusoid', frequency_hz=2.0))
    assert ref.velocity[0] == 0.0 and ref.acceleration[0] == 0.0
    assert start_warnings('sinusoid', ref) == []
    assert start_warnings('printer', build_reference(_params())) == []


def test_sinusoid_without_fade_in_is_warned_about():
    ref = build_reference(_params(profile='sinusoid', frequency_hz=2.0, fade_in_s=0.0))
    warnings = start_warnings('sinusoid', ref)
    assert len(warnings) == 1
    assert 'does not start at rest: ṙ(0) = 0.628319 m/s' in warnings[0]
    assert 'set fade_in_s > 0' in warnings[0]


def test_csv_starting_at_speed_is_warned_about(tmp_path):
    path = tmp_path / 'moving.csv'
    path.write_text('t,position,velocity\n' + ''.join(
        f'{n * 1e-3!r},{0.2 * n * 1e-3!r},0.2\n' for n in range(50)))
    ref = build_reference(_params(profile='csv', csv_path=str(path)))
    warnings = start_warnings('csv', ref)
    assert len(warnings) == 1 and 'ṙ(0) = 0.2 m/s' in warnings[0]
    assert 'fade_in_s' not in warnings[0]


def test_orchestrator_start_check_and_split():
    import io

    import numpy as np
    from rich.console import Console

    from ilc_motion.reference_start import check_reference_start, start_error_row
    from trajectory_server.profiles import printer_profile, sinusoid_profile
    out = io.StringIO()
    console = Console(file=out, width=400)
    at_rest = check_reference_start(printer_profile(), {'initial_position_m': 0.0}, console)
    assert at_rest['at_rest'] and at_rest['problems'] == [] and out.getvalue() == ''
    moved = check_reference_start(printer_profile(), {'initial_position_m': 0.02}, console)
    assert not moved['at_rest'] and "differs from the plant's initial position 0.02 m" in \
        moved['problems'][0]
    assert 'warning: the reference does not start' in out.getvalue()
    raw = sinusoid_profile(1e-3, 1.0, 0.05, 2.0, fade_in_s=0.0)
    assert check_reference_start(raw, {}, None)['problems'][0].startswith('ṙ(0) = 0.628319')
    row = start_error_row(3, np.zeros(1000), np.r_[np.full(200, 1e-3), np.full(800, 2e-6)],
                          1e-3)
    assert row == {'k': 3, 'window_s': 0.2, 'max_abs_error_start_m': 1e-3,
                   'max_abs_error_rest_m': 2e-6, 'rms_error_rest_m': pytest.approx(2e-6)}


def test_every_joint_start_is_checked_against_its_own_initial_position() -> None:
    from types import SimpleNamespace

    import numpy as np
    from ilc_motion.reference_start import check_reference_start
    ref = SimpleNamespace(position=np.array([[0.0, 0.1], [0.02, 0.03]]),
                          velocity=np.zeros((2, 2)), acceleration=np.zeros((2, 2)),
                          joint_names=('gantry_x', 'gantry_y'))
    params = {'initial_position_m': 0.0, 'gantry_y.initial_position_m': 0.02}
    assert check_reference_start(ref, params)['at_rest']
    moved = check_reference_start(ref, {'initial_position_m': 0.0})
    assert not moved['at_rest'] and moved['joints']['gantry_x']['at_rest']
    assert moved['problems'] and moved['problems'][0].startswith('gantry_y: ')
