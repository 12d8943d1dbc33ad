"""PD-type ILC update by hand, the Q-filter's lifted norm, settings validation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from ilc_controller.ilc import (ILCSettings, lead_learning_operator, pd_type_update,
                                q_filter)
from ilc_controller.laws.pd_type import PDTypeLaw

DT = 1e-3


def test_one_update_by_hand_with_lead_and_kd():
    du = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    s = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    st = ILCSettings(kp=0.5, kd_s=0.002, lead_samples=1)
    # (L s)[n] = 0.5 s[n+1] + 0.002 (s[n+1] - s[n]) / 1e-3, s past the end held at s[4]
    expected = du + np.array([
        0.5 * 2.0 + 2.0 * (2.0 - 1.0),
        0.5 * 4.0 + 2.0 * (4.0 - 2.0),
        0.5 * 8.0 + 2.0 * (8.0 - 4.0),
        0.5 * 16.0 + 2.0 * (16.0 - 8.0),
        0.5 * 16.0 + 2.0 * (16.0 - 16.0),
    ])
    np.testing.assert_allclose(pd_type_update(du, s, DT, st), expected, rtol=1e-14)


def test_lead_operator_edges():
    s = np.array([3.0, 5.0, 6.0])
    # λ = 0: derivative 0 at the first sample (s[-1] held at s[0])
    np.testing.assert_allclose(lead_learning_operator(s, 1.0, 1.0, 1.0, 0), [3.0, 7.0, 7.0])
    # λ = 2: every index past the end held at s[2]
    np.testing.assert_allclose(lead_learning_operator(s, 1.0, 1.0, 1.0, 2), [7.0, 6.0, 6.0])


def test_both_learning_signals_through_the_learner():
    n = 6
    trial = {'u_fb': np.arange(n, dtype=float) ** 2, 'e': np.linspace(0.0, 1e-3, n),
             'r': np.zeros(n), 'y': np.zeros(n)}
    du = np.full(n, 0.05)
    fb = PDTypeLaw(ILCSettings(kp=1.0, kd_s=0.0128, lead_samples=1), DT)
    assert fb.signal_key == 'u_fb'
    u = trial['u_fb']
    hand = du + np.array([u[min(k + 1, n - 1)] + 12.8 * (u[min(k + 1, n - 1)] - u[k])
                          for k in range(n)])
    np.testing.assert_allclose(fb.update(du, trial), hand, rtol=1e-14)

    err = PDTypeLaw(ILCSettings(kp=200.0, kd_s=4.0, lead_samples=0,
                                learning_signal='error'), DT)
    assert err.signal_key == 'e'
    e = trial['e']
    hand = du + np.array([200.0 * e[k] + 4.0 * (e[k] - e[max(k - 1, 0)]) / DT for k in range(n)])
    np.testing.assert_allclose(err.update(du, trial), hand, rtol=1e-13)
    with pytest.raises(ValueError, match="'e'"):
        err.update(du, {'u_fb': np.zeros(n)})


def _lifted(fn, n):
    return np.column_stack([fn(col) for col in np.eye(n)])


@pytest.mark.parametrize('cutoff, order', [(100.0, 2), (20.0, 2), (300.0, 4), (5.0, 1)])
def test_q_filter_lifted_norm_at_most_one_and_zero_phase(cutoff, order):
    q = _lifted(lambda x: q_filter(x, DT, cutoff, order), 300)
    assert np.linalg.norm(q, 2) <= 1.0 + 1e-12
    np.testing.assert_allclose(q, q.T, atol=1e-12)  # zero phase: Q = Hᵀ H, symmetric
    assert np.min(np.linalg.eigvalsh(0.5 * (q + q.T))) >= -1e-12


def test_filtfilt_padding_would_break_the_norm_bound():
    """Why the Q-filter does not call scipy's filtfilt: its edge handling has a lifted
    norm above 1 (default padding, padlen=0 and Gustafsson's method).
    """
    b, a = scipy.signal.butter(2, 100.0, fs=1.0 / DT)
    for kwargs in ({}, {'padlen': 0}, {'method': 'gust'}):
        q = _lifted(lambda x, kwargs=kwargs: scipy.signal.filtfilt(b, a, x, **kwargs), 300)
        assert np.linalg.norm(q, 2) > 1.0 + 1e-3


def test_q_filter_identity_at_zero_cutoff_and_passes_dc_inside():
    x = np.random.default_rng(0).normal(size=50)
    np.testing.assert_array_equal(q_filter(x, DT, 0.0), x)
    st = ILCSettings(kp=0.0, kd_s=0.0, q_cutoff_hz=0.0)
    np.testing.assert_array_equal(pd_type_update(x, np.zeros(50), DT, st), x)
    y = q_filter(np.ones(2000), DT, 100.0)
    np.testing.assert_allclose(y[200:-200], 1.0, atol=1e-9)
    # a 5 Hz sine passes with unit gain and no phase shift away from the edges
    t = np.arange(2000) * DT
    sine = np.sin(2 * np.pi * 5 * t)
    np.testing.assert_allclose(q_filter(sine, DT, 100.0)[200:-200], sine[200:-200], atol=1e-4)


@pytest.mark.parametrize('kwargs, field', [
    ({'learning_signal': 'position'}, 'learning_signal'),
    ({'lead_samples': -1}, 'lead_samples'),
    ({'lead_samples': 1.5}, 'lead_samples'),
    ({'q_cutoff_hz': -1.0}, 'q_cutoff_hz'),
    ({'q_order': 0}, 'q_order'),
    ({'kp': float('nan')}, 'kp'),
    ({'kd_s': float('inf')}, 'kd_s'),
])
def test_invalid_settings_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ILCSettings(**kwargs)


def test_cutoff_above_nyquist_and_bad_inputs():
    with pytest.raises(ValueError, match='Nyquist'):
        PDTypeLaw(ILCSettings(q_cutoff_hz=500.0), DT)
    st = ILCSettings()
    with pytest.raises(ValueError, match='length'):
        pd_type_update(np.zeros(3), np.zeros(4), DT, st)
    with pytest.raises(ValueError, match='non-finite'):
        pd_type_update(np.zeros(3), np.array([0.0, np.nan, 0.0]), DT, st)
    with pytest.raises(ValueError, match='dt'):
        pd_type_update(np.zeros(3), np.zeros(3), 0.0, st)
