"""Params file checks (the lockstep counters are tested in test_array_codec.py)."""
import pytest

from ilc_motion_common.params import params_file_problems


@pytest.mark.parametrize('text, message', [
    ('pd_controller:\n  ros__parameters:\n    kp_a_per_m: [1.0\n', 'not valid YAML at line'),
    ('pd_controller:\n  ros__parameters:\n    kp: 1\n   kd: 2\n', 'not valid YAML at line'),
    ('pd_controller:\n  parameters:\n    kp_a_per_m: 1.0\n', 'no ros__parameters section'),
    ('- 1\n- 2\n', 'must be a mapping'),
    ('', 'empty'),
    ('pd_controller:\n  ros__parameters: 3\n', 'must be a mapping of parameter names'),
])
def test_params_file_problems(tmp_path, text, message):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    (problem,) = params_file_problems(['node', '--ros-args', '--params-file', str(path)])
    assert message in problem and str(path) in problem


def test_params_file_problems_accepts_good_files_and_reports_missing_ones(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text('/**:\n  ros__parameters:\n    a: 1\nns:\n  node:\n    ros__parameters:\n'
                    '      b: 2\n')
    assert params_file_problems(['--params-file', str(good)]) == []
    (problem,) = params_file_problems(['--params-file', str(tmp_path / 'missing.yaml')])
    assert 'cannot read it' in problem
