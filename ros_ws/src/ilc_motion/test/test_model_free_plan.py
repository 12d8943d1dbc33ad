"""Model-free ILC over the experiment: the plan's phases (ILC and EXCITATION trials
alternate after the LFFC ones, EXCITATION first) and the learner's per-joint sequence (JointLaws:
excitation_input, set_excitation, update) equal to ModelFreeILC driven by hand.
"""
import numpy as np
import pytest

from ilc_controller.joint_laws import JointLaws
from ilc_controller.laws import ModelFreeILC, ModelFreeSettings, needs_excitation
from ilc_motion.experiment import plan_excitation, trial_phase
from ilc_motion_common.array_codec import PHASE_NAMES

DT = 1e-3


def phases(n, lffc, excitation, pd_only=False):
    return [PHASE_NAMES[trial_phase(k, lffc, pd_only, excitation)] for k in range(n)]


def test_the_plan_alternates_ilc_and_excitation_for_model_free():
    assert phases(7, 1, True) == ['pd', 'lffc', 'excitation', 'ilc', 'excitation', 'ilc',
                                  'excitation']
    assert phases(4, 0, True) == ['pd', 'excitation', 'ilc', 'excitation']
    assert phases(5, 1, False) == ['pd', 'lffc', 'ilc', 'ilc', 'ilc']   # unchanged
    assert phases(3, 1, True, pd_only=True) == ['pd', 'pd', 'pd']


def test_plan_excitation_follows_the_learners_effective_law():
    assert plan_excitation({'ilc_learner': {'law': 'model_free', 'enabled': True}})
    assert not plan_excitation({'ilc_learner': {'law': 'model_free', 'enabled': False}})
    for law in ('pd_type', 'norm_optimal', 'gradient', 'inverse'):
        assert not plan_excitation({'ilc_learner': {'law': law, 'enabled': True}})
    assert needs_excitation('model_free') and not needs_excitation('pd_type')
    with pytest.raises(ValueError, match='law must be one of'):
        needs_excitation('nope')


def test_joint_laws_drive_model_free_like_the_law_by_hand():
    """Two joints, each its own ModelFreeILC: JointLaws' excitation input and update
    equal the same laws driven row by row by hand.
    """
    rng = np.random.default_rng(3)
    n = 300
    settings = [ModelFreeSettings(step_size=1e4, excitation_a=0.05),
                ModelFreeSettings(step_size=3e4, excitation_a=0.02)]
    laws = JointLaws([ModelFreeILC(s, DT) for s in settings], ('x', 'y'))
    hand = [ModelFreeILC(s, DT) for s in settings]
    assert laws.needs_excitation
    du = rng.normal(0, 0.01, (2, n))
    trial = {'t': np.arange(n) * DT, 'e': rng.normal(0, 1e-4, (2, n))}
    exc = laws.excitation_input(du, trial)
    by_hand = np.vstack([h.excitation_input(du[j], {'e': trial['e'][j]})
                         for j, h in enumerate(hand)])
    np.testing.assert_array_equal(exc, by_hand)
    assert not np.allclose(exc, du)            # it is perturbed
    trial_exc = {'t': trial['t'], 'e': rng.normal(0, 1e-4, (2, n))}
    laws.set_excitation(trial_exc)
    for j, h in enumerate(hand):
        h.set_excitation({'e': trial_exc['e'][j]})
    nxt = laws.update(du, trial)
    np.testing.assert_array_equal(
        nxt, np.vstack([h.update(du[j], {'e': trial['e'][j]}) for j, h in enumerate(hand)]))
    with pytest.raises(ValueError, match='joint x: model_free: run the excitation trial'):
        laws.update(du, trial)              # the excitation is used once


def test_joint_laws_without_excitation_refuse_it():
    from ilc_controller.laws import make_law, settings_from_params
    from ilc_controller.ilc_learner_node import PARAMETERS
    p = {spec.name: spec.default for spec in PARAMETERS}
    law = make_law('pd_type', settings_from_params('pd_type', p), None, DT)
    laws = JointLaws([law], ('x',))
    assert not laws.needs_excitation
    with pytest.raises(ValueError, match='needs no excitation trial'):
        laws.excitation_input(np.zeros((1, 10)), {'e': np.zeros((1, 10))})
