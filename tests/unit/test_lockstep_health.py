"""Lockstep counters in the trial data label, label extras, and params file checks."""
import numpy as np
import pytest

from ilc_motion_common.array_codec import (TRIAL_SIGNALS, CodecError, decode_feedforward,
                                           decode_trial, encode_feedforward, encode_trial,
                                           label_fields, trial_index)
from ilc_motion_common.lockstep import LockstepCounters, health_from_label
from ilc_motion_common.params import params_file_problems


def signals(n=3):
    return {name: np.arange(n, dtype=float) + i for i, name in enumerate(TRIAL_SIGNALS)}


def test_counters_round_trip_through_the_trial_label():
    c = LockstepCounters()
    assert c.valid and c.clean
    c.dup, c.stale = 1, 2
    dims, data = encode_trial(4, signals(), c.label_fields())
    assert dims[0][0].endswith(';valid=1;lost=0;dup=1;stale=2;bad=0')
    k, decoded = decode_trial(dims, data)          # old decoders keep working
    assert k == 4 and list(decoded) == list(TRIAL_SIGNALS)
    assert trial_index(dims[0][0]) == 4
    health = health_from_label(label_fields(dims))
    assert health.valid and health.reported
    assert health.counts == {'lost': 0, 'dup': 1, 'stale': 2, 'bad': 0}


def test_lost_samples_or_a_conflict_make_the_trial_invalid():
    c = LockstepCounters(lost=2)
    assert not c.valid and c.label_fields()['valid'] == 0
    assert not health_from_label({'valid': '0', 'lost': '2'}).valid
    # lost > 0 is invalid even if a producer forgot valid=0
    assert not health_from_label({'lost': '1'}).valid
    assert not LockstepCounters(bad=1, conflicts=1).valid
    assert LockstepCounters(bad=5).valid       # bad states are not integrated: still valid
    c.reset()
    assert c.clean and c.valid


def test_a_label_without_counters_is_valid_but_not_reported():
    health = health_from_label({'trial': '0', 'signals': 't'})
    assert health.valid and not health.reported


@pytest.mark.parametrize('fields', [{'lost': 'x'}, {'lost': '-1'}, {'valid': 'yes'}])
def test_malformed_counters_raise(fields):
    with pytest.raises(ValueError):
        health_from_label(fields)


def test_feedforward_extra_fields():
    dims, data = encode_feedforward(6, np.zeros(3), {'learning': 'frozen', 'best_trial': 2})
    assert dims[0][0] == 'trial=6;learning=frozen;best_trial=2'
    assert decode_feedforward(dims, data)[0] == 6
    assert label_fields(dims)['best_trial'] == '2'


@pytest.mark.parametrize('extra', [{'a;b': 1}, {'a': 'x=y'}, {'trial': 3}, {'': 1}])
def test_bad_extra_fields_are_refused(extra):
    with pytest.raises(CodecError):
        encode_feedforward(0, np.zeros(2), extra)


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
