"""The law over several joints (ilc_controller.joint_laws.joint_laws) and the coupled
model file it learns on (ilc_model.coupled_file): a MIMO law once over all joints on
the coupled model, a one-joint law per joint on its joint's own model.
"""
import dataclasses

import numpy as np
import pytest

from ilc_controller.joint_laws import CoupledLaw, JointLaws, joint_laws
from ilc_controller.laws import (JointModels, MimoNormOptimalSettings, NormOptimalSettings,
                                 make_law, model_from_file, multi_joint_refusal)
from ilc_controller.laws.mimo_gradient import MimoGradientSettings
from ilc_controller.laws.mimo_norm_optimal import MimoNormOptimalILC
from ilc_model.coupled_file import coupled_document, coupled_model, write_coupled_model
from ilc_model.errors import ModelFileError
from ilc_model.mimo_model import MimoModel, coupled_closed_loop
from ilc_model.model_file import rigid_slider_source
from ilc_model.multi_axis import MultiAxisSimulation
from ilc_model.simulation import SliderSimulation
from ilc_model.slider import LinearFrictionPlant, RigidParams

DT = 1e-3
JOINTS = ('gantry_x', 'gantry_y')
SIM = ({'mass_kg': 0.9, 'motor_constant_n_per_a': 5.7, 'viscous_friction_ns_per_m': 6.0,
        'coulomb_friction_n': 1.0, 'coulomb_slope_s_per_m': 1000.0, 'dt_s': DT},
       {**dataclasses.asdict(RigidParams()), 'dt_s': DT})
PD = ({'kp_a_per_m': 623.3, 'kd_as_per_m': 12.84}, {'kp_a_per_m': 207.8, 'kd_as_per_m': 4.10})


def _doc(coupling: float = 0.07) -> dict:
    return coupled_document(JOINTS, SIM, PD, [0.0, coupling, coupling, 0.0])


def _gantry(names: tuple = JOINTS) -> MimoModel:
    """The coupled gantry's model, its joints named ``names``."""
    m = coupled_model(_doc(), DT)
    return MimoModel(m.a, m.b, m.c, m.d, DT, joint_names=names)


def _trial(n: int = 300) -> dict:
    rng = np.random.default_rng(2)
    e = 1e-3 * rng.standard_normal((2, n))
    return {'t': np.arange(n) * DT, 'e': e, 'u_fb': rng.standard_normal((2, n)),
            'v': 1e-2 * rng.standard_normal((2, n))}


def test_the_coupled_file_is_the_coupled_closed_loop_of_the_simulation(tmp_path) -> None:
    path = write_coupled_model(tmp_path / 'gantry.yaml', _doc())
    model = model_from_file('mimo_norm_optimal', path, DT)
    plants = [LinearFrictionPlant.rigid(RigidParams(**{k: v for k, v in s.items()
                                                       if k != 'dt_s'})) for s in SIM]
    sim = MultiAxisSimulation([SliderSimulation(p, DT) for p in plants], JOINTS,
                              [0.0, 0.07, 0.07, 0.0])
    want = coupled_closed_loop(sim, [g['kp_a_per_m'] for g in PD],
                               [g['kd_as_per_m'] for g in PD])
    assert model.joint_names == JOINTS
    for key in 'abcd':
        np.testing.assert_allclose(getattr(model, key), getattr(want, key), rtol=0, atol=1e-14)
    # the coupling is in B: joint x's current moves joint y (and not without it)
    states_y = slice(2, 4)
    assert np.max(np.abs(model.b[states_y, 0])) > 1e-6
    no_coupling = coupled_model(_doc(0.0), DT)
    assert np.max(np.abs(no_coupling.b[states_y, 0])) == 0.0


def test_a_bad_joint_entry_is_refused_naming_the_joint() -> None:
    doc = _doc()
    doc['joints'][1]['pd'] = {'kp_a_per_m': 207.8}
    with pytest.raises(ModelFileError, match='joint gantry_y: pd: missing'):
        coupled_model(doc, DT)
    with pytest.raises(ModelFileError, match='force_coupling'):
        coupled_model({**_doc(), 'force_coupling': [0.0, 0.1]}, DT)
    with pytest.raises(ModelFileError, match='unknown keys'):
        coupled_model({**_doc(), 'coupling': 1}, DT)


def test_a_mimo_law_runs_once_over_all_joints() -> None:
    model = _gantry()
    st = MimoNormOptimalSettings(error_weight=1e6)
    laws = joint_laws('mimo_norm_optimal', [st, st], JOINTS, model, DT, 2.0)
    assert isinstance(laws, CoupledLaw) and not laws.needs_excitation
    du, trial = np.zeros((2, 300)), _trial()
    got = laws.update(du, trial)
    want = MimoNormOptimalILC(st, model, DT, 2.0).update(du, trial)
    np.testing.assert_array_equal(got, want)
    # ... which is not the per-joint law: the cross terms act
    assert np.max(np.abs(got)) > 0.0
    with pytest.raises(ValueError, match='no excitation trial'):
        laws.excitation_input(du, trial)


def test_per_joint_weights_are_the_joint_factors_and_the_rest_must_agree() -> None:
    model = _gantry()
    x = MimoNormOptimalSettings(error_weight=1e6, change_weight=1.0)
    y = MimoNormOptimalSettings(error_weight=4e6, change_weight=0.5)
    laws = joint_laws('mimo_norm_optimal', [x, y], JOINTS, model, DT, 10.0)
    du, trial = np.zeros((2, 300)), _trial()
    want = MimoNormOptimalILC(x, model, DT, 10.0, joint_error_scale=[1.0, 4.0],
                              joint_change_scale=[1.0, 0.5]).update(du, trial)
    np.testing.assert_allclose(laws.update(du, trial), want, rtol=0, atol=1e-15)
    plain = MimoNormOptimalILC(x, model, DT, 10.0).update(du, trial)
    assert np.max(np.abs(want - plain)) > 1e-6 * np.max(np.abs(plain))
    with pytest.raises(ValueError, match='one input_weight for all joints: joint gantry_y'):
        joint_laws('mimo_norm_optimal', [x, dataclasses.replace(x, input_weight=1.0)],
                   JOINTS, model, DT, 10.0)
    g = MimoGradientSettings()
    with pytest.raises(ValueError, match='one step_fraction for all joints'):
        joint_laws('mimo_gradient', [g, dataclasses.replace(g, step_fraction=0.3)], JOINTS,
                   model, DT, 10.0)


def test_a_mimo_law_needs_the_coupled_model_of_its_joints() -> None:
    st = MimoNormOptimalSettings()
    one_joint = rigid_slider_source({'rigid_slider': {}, 'pd': PD[1]}, DT)
    for model, why in ((one_joint, 'got DesignModel'),
                       (_gantry(('gantry_y', 'gantry_x')), 'got a model of joints')):
        with pytest.raises(ValueError, match=why):
            joint_laws('mimo_norm_optimal', [st, st], JOINTS, model, DT, 10.0)


def test_a_one_joint_law_takes_each_joints_own_model(tmp_path) -> None:
    path = write_coupled_model(tmp_path / 'gantry.yaml', _doc())
    models = model_from_file('norm_optimal', path, DT)
    assert isinstance(models, JointModels) and models.joint_names == JOINTS
    st = NormOptimalSettings()
    laws = joint_laws('norm_optimal', [st, st], JOINTS, models, DT, 10.0)
    assert isinstance(laws, JointLaws)
    du, trial = np.zeros((2, 300)), _trial()
    got = laws.update(du, trial)
    for j in range(2):   # each joint's LTV law on its own rigid slider and PD
        own = rigid_slider_source({'rigid_slider': {k: v for k, v in SIM[j].items()
                                                    if k != 'dt_s'}, 'pd': PD[j]}, DT, True)
        want = make_law('norm_optimal', st, own, DT, 10.0).update(
            du[j], {name: v if v.ndim == 1 else v[j] for name, v in trial.items()})
        np.testing.assert_allclose(got[j], want, rtol=0, atol=1e-15)
    assert np.max(np.abs(got[0] - got[1])) > 0.0
    with pytest.raises(ValueError, match="the learner \\['a', 'b'\\]"):
        joint_laws('norm_optimal', [st, st], ('a', 'b'), models, DT, 10.0)
    with pytest.raises(ValueError, match='needs a model of each joint'):
        joint_laws('norm_optimal', [st, st], JOINTS, models.models[0], DT, 10.0)


def test_several_joints_need_a_model_file_for_a_model_based_law() -> None:
    for law in ('mimo_norm_optimal', 'norm_optimal', 'constrained'):
        assert 'coupled model file' in multi_joint_refusal(law, JOINTS)
        assert multi_joint_refusal(law, JOINTS, 'design_model.yaml') is None
        assert multi_joint_refusal(law, JOINTS[:1]) is None
    assert multi_joint_refusal('pd_type', JOINTS) is None
