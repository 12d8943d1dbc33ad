"""Trial store: round trip, atomic writes, latest()."""

from __future__ import annotations

import os

import numpy as np
import pytest

from ilc_controller.trial_store import TrialStore

SIGNALS = ('t', 'r', 'y', 'v', 'e', 'u_fb', 'u_ff', 'u')


def _trial(n=8, seed=0):
    rng = np.random.default_rng(seed)
    return {name: rng.normal(size=n) for name in SIGNALS}


def test_round_trip(tmp_path):
    store = TrialStore(tmp_path / 'trials')
    trial, nxt = _trial(), np.linspace(-1, 1, 8)
    path = store.save(7, trial, nxt)
    assert path.name == 'trial_0007.npz' and path.is_file()
    assert store.has(7) and not store.has(6)
    got = store.load(7)
    for name in SIGNALS:
        np.testing.assert_array_equal(got[name], trial[name])
    np.testing.assert_array_equal(got['next_delta_u'], nxt)
    assert got['trial'] == 7
    assert store.latest()[0] == 7
    np.testing.assert_array_equal(store.latest()[1], nxt)


def test_latest_scans_the_directory(tmp_path):
    store = TrialStore(tmp_path)
    assert store.latest() is None
    for k in (0, 1, 2, 10):
        store.save(k, _trial(seed=k), np.full(8, float(k)))
    (tmp_path / '.trial_0011.abc.tmp').write_bytes(b'half a file')  # crashed writer
    (tmp_path / 'notes.txt').write_text('not a trial')
    k, nxt = TrialStore(tmp_path).latest()  # a fresh store (restarted learner)
    assert k == 10
    np.testing.assert_array_equal(nxt, np.full(8, 10.0))
    assert store.indices() == [0, 1, 2, 10]


def test_latest_skips_an_unreadable_newest_file(tmp_path):
    store = TrialStore(tmp_path)
    store.save(3, _trial(), np.ones(8))
    (tmp_path / 'trial_0004.npz').write_bytes(b'garbage')
    with pytest.warns(RuntimeWarning, match='trial 4'):
        k, nxt = store.latest()
    assert k == 3
    with pytest.raises(ValueError, match='unreadable'):
        store.load(4)
    with pytest.raises(FileNotFoundError):
        store.load(5)


def test_failed_write_leaves_the_previous_file_and_no_temp(tmp_path, monkeypatch):
    store = TrialStore(tmp_path)
    store.save(1, _trial(), np.zeros(8))
    before = (tmp_path / 'trial_0001.npz').read_bytes()

    def broken_savez(fh, **arrays):
        fh.write(b'PK\x03\x04 partial')
        raise OSError('disk full')

    monkeypatch.setattr(np, 'savez', broken_savez)
    with pytest.raises(OSError, match='disk full'):
        store.save(1, _trial(seed=5), np.ones(8))
    assert (tmp_path / 'trial_0001.npz').read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ['trial_0001.npz']


def test_overwrite_uses_replace(tmp_path, monkeypatch):
    store = TrialStore(tmp_path)
    calls = []
    real = os.replace
    monkeypatch.setattr(os, 'replace', lambda a, b: (calls.append((a, b)), real(a, b))[1])
    store.save(2, _trial(), np.zeros(8))
    store.save(2, _trial(), np.ones(8))
    assert len(calls) == 2 and all(str(b).endswith('trial_0002.npz') for _, b in calls)
    np.testing.assert_array_equal(store.load(2)['next_delta_u'], np.ones(8))


def test_bad_arguments(tmp_path):
    store = TrialStore(tmp_path)
    with pytest.raises(ValueError, match='reserved'):
        store.save(0, {'next_delta_u': np.zeros(2)}, np.zeros(2))
    with pytest.raises(ValueError, match='trial index'):
        store.save(-1, _trial(), np.zeros(8))


def test_unfreeze_requests_are_recorded_atomically_and_cleared(tmp_path):
    store = TrialStore(tmp_path)
    assert store.unfreeze_requests() == []
    store.record_unfreeze_request(5)
    store.record_unfreeze_request(9)
    assert TrialStore(tmp_path).unfreeze_requests() == [5, 9]
    assert sorted(p.name for p in tmp_path.iterdir()) == ['unfreeze_requests.json']
    assert store.indices() == []                 # not taken for a trial file
    store.clear_unfreeze_requests()
    assert store.unfreeze_requests() == []
    store.clear_unfreeze_requests()              # nothing to clear: no error


@pytest.mark.parametrize('text', ['{"before_trial": [1, -2]}', '[1, 2]', '{not json',
                                  '{"before_trial": [true]}'])
def test_malformed_unfreeze_requests_are_a_clear_error(tmp_path, text):
    store = TrialStore(tmp_path)
    store.unfreeze_requests_path.write_text(text)
    with pytest.raises(ValueError, match='unfreeze_requests.json'):
        store.unfreeze_requests()
