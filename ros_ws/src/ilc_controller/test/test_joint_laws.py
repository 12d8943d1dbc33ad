"""One learning law per joint (ilc_controller.joint_laws): the learner's n-joint update
is the one-joint laws' updates, row by row.
"""
import math

import numpy as np
import pytest

from ilc_controller.ilc import ILCSettings, pd_type_update
from ilc_controller.joint_laws import JointLaws
from ilc_controller.laws import make_law

DT = 1e-3
JOINTS = ('gantry_x', 'gantry_y')
SETTINGS = (ILCSettings(), ILCSettings(kp=0.8, kd_s=0.02, lead_samples=2, q_cutoff_hz=150.0,
                                       q_order=3))


def _trial(n: int = 400) -> dict:
    rng = np.random.default_rng(5)
    t = np.arange(n) * DT
    r = np.vstack([np.sin(t * 4.0), 0.5 * np.cos(t * 3.0)])
    y = r - 1e-3 * rng.standard_normal((2, n))
    u_fb = rng.standard_normal((2, n))
    return {'t': t, 'r': r, 'y': y, 'v': np.zeros((2, n)), 'e': r - y, 'u_fb': u_fb,
            'u_ff': np.zeros((2, n)), 'u': u_fb}


def test_two_joints_are_two_one_joint_pd_type_updates():
    trial = _trial()
    du = np.vstack([np.full(400, 0.1), np.linspace(-0.2, 0.2, 400)])
    laws = JointLaws([make_law('pd_type', s, None, DT) for s in SETTINGS], JOINTS)
    got = laws.update(du, trial)
    assert got.shape == (2, 400)
    for j, s in enumerate(SETTINGS):
        np.testing.assert_array_equal(got[j], pd_type_update(du[j], trial['u_fb'][j], DT, s))
    assert not laws.limit_active and laws.limited_samples == 0


def test_the_current_limit_is_counted_over_the_joints_and_errors_name_the_joint():
    trial = _trial()
    laws = JointLaws([make_law('pd_type', s, None, DT, current_limit_a=0.5) for s in SETTINGS],
                     JOINTS)
    got = laws.update(np.zeros((2, 400)), trial)
    assert np.max(np.abs(got)) <= 0.5 and laws.limit_active
    assert laws.limited_samples == sum(law.limited_samples for law in laws.laws) > 0
    with pytest.raises(ValueError, match=r'shape \(400,\), expected \(2, N\)'):
        laws.update(np.zeros(400), trial)
    bad = dict(trial, u_fb=trial['u_fb'].copy())
    bad['u_fb'][1, 7] = math.nan
    with pytest.raises(ValueError, match='joint gantry_y: signal contains non-finite'):
        laws.update(np.zeros((2, 400)), bad)
    with pytest.raises(ValueError, match='give one per joint'):
        JointLaws(laws.laws, ('a',))
