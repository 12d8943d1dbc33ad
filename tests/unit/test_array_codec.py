"""Round trips and error cases of the whole-trial array layouts."""
import numpy as np
import pytest

from ilc_motion_common.array_codec import (TRIAL_SIGNALS, CodecError, decode_feedforward,
                                           decode_trial, encode_feedforward, encode_trial,
                                           parse_label, trial_index)


def test_feedforward_round_trip():
    delta_u = np.linspace(-1.0, 1.0, 7)
    dims, data = encode_feedforward(5, delta_u)
    assert dims == [('trial=5', 7, 7)]
    k, decoded = decode_feedforward(dims, data)
    assert k == 5
    np.testing.assert_array_equal(decoded, delta_u)


def test_trial_round_trip_keeps_every_signal_in_order():
    n = 4
    signals = {name: np.arange(n, dtype=float) + 10 * i for i, name in enumerate(TRIAL_SIGNALS)}
    dims, data = encode_trial(3, signals)
    assert dims[0] == (f'trial=3;signals={",".join(TRIAL_SIGNALS)}', len(TRIAL_SIGNALS),
                       len(TRIAL_SIGNALS) * n)
    assert dims[1] == ('sample', n, n)
    k, decoded = decode_trial(dims, data)
    assert k == 3
    assert list(decoded) == list(TRIAL_SIGNALS)
    for name in TRIAL_SIGNALS:
        np.testing.assert_array_equal(decoded[name], signals[name])


def test_trial_with_missing_or_ragged_signals_is_refused():
    signals = {name: np.zeros(3) for name in TRIAL_SIGNALS}
    with pytest.raises(CodecError, match='lacks'):
        encode_trial(0, {k: v for k, v in signals.items() if k != 'y'})
    signals['e'] = np.zeros(2)
    with pytest.raises(CodecError, match='differ in length'):
        encode_trial(0, signals)


@pytest.mark.parametrize('label', ['', 'trial=', 'trial=x', 'k=3', 'trial=-1', 'trial'])
def test_bad_trial_labels(label):
    with pytest.raises(CodecError):
        trial_index(label)


def test_feedforward_with_wrong_size_is_refused():
    with pytest.raises(CodecError, match='size'):
        decode_feedforward([('trial=1', 5, 5)], np.zeros(4))
    with pytest.raises(CodecError, match='1 dimension'):
        decode_feedforward([], np.zeros(4))


def test_trial_data_with_wrong_size_is_refused():
    dims, data = encode_trial(0, {name: np.zeros(3) for name in TRIAL_SIGNALS})
    with pytest.raises(CodecError, match='values'):
        decode_trial(dims, data[:-1])


def test_parse_label_fields():
    assert parse_label('trial=2;signals=t,r') == {'trial': '2', 'signals': 't,r'}


def test_extra_signals_follow_the_standard_ones_in_mapping_order():
    n = 4
    signals = {name: np.full(n, float(i)) for i, name in enumerate(TRIAL_SIGNALS)}
    extra = {'u_lffc': np.full(n, 10.0), 'lffc_a_m': np.full(n, 11.0),
             'lffc_b_m': np.full(n, 12.0)}
    mixed = dict(extra)
    mixed.update(signals)   # extras first in the mapping: still after TRIAL_SIGNALS
    dims, data = encode_trial(2, mixed, {'valid': 1, 'lffc': 1})
    names = list(TRIAL_SIGNALS) + list(extra)
    assert dims[0] == (f'trial=2;signals={",".join(names)};valid=1;lffc=1', len(names),
                       len(names) * n)
    k, decoded = decode_trial(dims, data)
    assert k == 2 and list(decoded) == names
    for name in names:
        np.testing.assert_array_equal(decoded[name], mixed[name])
    with pytest.raises(CodecError, match='differ in length'):
        encode_trial(0, {**signals, 'u_lffc': np.zeros(n + 1)})
    with pytest.raises(CodecError, match='signal name'):
        encode_trial(0, {**signals, 'a,b': np.zeros(n)})
