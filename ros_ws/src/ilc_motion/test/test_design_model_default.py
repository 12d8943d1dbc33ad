"""The default design model of a run: the rigid slider with the run's own slider_sim
parameters and PD (``ilc_motion.design_model``, ``model_file``'s ``rigid_slider`` kind),
kept LTV for norm_optimal; a model_file the experiment sets is kept; the design check
analyses the same model.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import yaml

pytest.importorskip('control')

from ilc_controller.laws import model_from_file  # noqa: E402
from ilc_model.model_file import (ModelFileError, load_design_model,  # noqa: E402
                                  write_rigid_slider_model)
from ilc_model.pd_loop import FrictionLinearisation, closed_loop_lti  # noqa: E402
from ilc_model.slider import LinearFrictionPlant, RigidParams  # noqa: E402

DT = 1e-3
SIM = {'mass_kg': 0.39, 'motor_constant_n_per_a': 5.5, 'viscous_friction_ns_per_m': 2.5,
       'coulomb_friction_n': 0.6, 'coulomb_slope_s_per_m': 800.0, 'model': 'rigid',
       'dt_s': DT, 'noise_std_m': 0.0}
PD = {'kp_a_per_m': 180.0, 'kd_as_per_m': 3.5, 'lffc_gain_bias': 0.0}


def _expected_plant():
    return LinearFrictionPlant.rigid(RigidParams(0.39, 5.5, 2.5, 0.6, 800.0))


def test_written_file_loads_to_the_model_of_those_parameters(tmp_path):
    path = write_rigid_slider_model(tmp_path / 'design_model.yaml', SIM, PD)
    doc = yaml.safe_load(path.read_text())
    assert doc == {'rigid_slider': {'mass_kg': 0.39, 'motor_constant_n_per_a': 5.5,
                                    'viscous_friction_ns_per_m': 2.5, 'coulomb_friction_n': 0.6,
                                    'coulomb_slope_s_per_m': 800.0},
                   'pd': {'kp_a_per_m': 180.0, 'kd_as_per_m': 3.5}}
    ltv = model_from_file('norm_optimal', path, DT)
    assert isinstance(ltv, FrictionLinearisation)
    v = 0.05 * np.sin(np.linspace(0.0, 6.0, 300)) ** 3          # through rest and motion
    want = FrictionLinearisation(_expected_plant(), DT, 180.0, 3.5).model(v)
    got = ltv.model(v)
    for key in ('a', 'b', 'c', 'd'):
        np.testing.assert_allclose(getattr(got, key), getattr(want, key), rtol=0, atol=1e-12)
    lti_want = closed_loop_lti(_expected_plant(), DT, 180.0, 3.5)
    for law in ('gradient', 'inverse'):
        lti = model_from_file(law, path, DT)
        assert not lti.ltv
        np.testing.assert_allclose(lti.a, lti_want.a, rtol=0, atol=1e-12)
        np.testing.assert_allclose(lti.b, lti_want.b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(load_design_model(path, DT).a, lti_want.a, rtol=0, atol=1e-12)
    # not the Table-1 (0.3 kg) model
    table1 = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 180.0, 3.5)
    assert np.max(np.abs(table1.b - lti_want.b)) > 1e-4 * np.max(np.abs(lti_want.b))


def test_a_user_file_may_give_only_the_mass(tmp_path):
    path = tmp_path / 'mass_off.yaml'
    path.write_text(yaml.safe_dump({'rigid_slider': {'mass_kg': 0.3},
                                    'pd': {'kp_a_per_m': 207.8, 'kd_as_per_m': 4.1}}))
    got = model_from_file('gradient', path, DT)
    want = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.1)
    np.testing.assert_allclose(got.a, want.a, rtol=0, atol=1e-12)


@pytest.mark.parametrize('doc, match', [
    ({'rigid_slider': {'mass_kg': 0.3}}, 'must be mappings'),
    ({'rigid_slider': {'mass': 0.3}, 'pd': {'kp_a_per_m': 1.0, 'kd_as_per_m': 1.0}},
     r"rigid_slider: unknown keys \['mass'\]"),
    ({'rigid_slider': {}, 'pd': {'kp_a_per_m': 1.0}}, r"pd: missing \['kd_as_per_m'\]"),
    ({'rigid_slider': {'mass_kg': -1.0}, 'pd': {'kp_a_per_m': 1.0, 'kd_as_per_m': 1.0}},
     'mass_kg'),
    ({'rigid_slider': {'mass_kg': 'heavy'}, 'pd': {'kp_a_per_m': 1.0, 'kd_as_per_m': 1.0}},
     'must be a finite number'),
    ({'rigid_slider': {}, 'pd': {'kp_a_per_m': 1.0, 'kd_as_per_m': 1.0}, 'plant': {}},
     'unknown keys'),
])
def test_bad_rigid_slider_files(tmp_path, doc, match):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ModelFileError, match=match):
        model_from_file('norm_optimal', path, DT)


def _effective(**learner):
    from ilc_motion.experiment import node_defaults
    eff = {name: node_defaults(name) for name in ('slider_sim', 'pd_controller', 'ilc_learner')}
    eff['slider_sim']['mass_kg'] = 0.39
    eff['ilc_learner'].update(learner)
    return eff


def test_the_run_gives_the_learner_its_own_design_model(tmp_path):
    from ilc_motion.design_model import DESIGN_MODEL_FILE, provide_design_model
    eff = _effective(law='norm_optimal')
    spec = SimpleNamespace(name='ilc_learner', parameters={'law': 'norm_optimal'})
    other = SimpleNamespace(name='slider_sim', parameters={})
    path = provide_design_model(tmp_path, [other, spec], eff)
    assert path == (tmp_path / DESIGN_MODEL_FILE).resolve()
    assert spec.parameters['model_file'] == eff['ilc_learner']['model_file'] == str(path)
    assert other.parameters == {}
    src = model_from_file('norm_optimal', path, DT)
    assert isinstance(src, FrictionLinearisation)
    assert src.plant.b_i[0] == pytest.approx(5.7 / 0.39, rel=1e-12)
    # an explicit model file (a design 30 % off) and a law without a model stay as they are
    for learner in ({'law': 'norm_optimal', 'model_file': '/x/mass_off.yaml'},
                    {'law': 'pd_type'}):
        eff = _effective(**learner)
        spec = SimpleNamespace(name='ilc_learner', parameters=dict(learner))
        assert provide_design_model(tmp_path / 'other', [spec], eff) is None
        assert spec.parameters == learner
        assert eff['ilc_learner']['model_file'] == learner.get('model_file', '')


def test_the_design_check_analyses_the_same_model(tmp_path, load_script, capsys):
    """Without a model_file the analysis uses the configured slider (0.39 kg), as the
    run's file; with the run's params.yaml it reads that file: the same numbers.
    """
    from ilc_motion.design_model import provide_design_model
    command = load_script('analyze_convergence')
    config = tmp_path / 'c.yaml'
    config.write_text(yaml.safe_dump({'slider_sim': {'mass_kg': 0.39},
                                      'ilc_learner': {'law': 'gradient'}}))
    args = ['--n-lift', '60', '--no-predict']
    assert command.main(['--config', str(config)] + args) == 0
    plain = capsys.readouterr().out
    assert 'rigid slider of the configured slider_sim (mass 0.39 kg), PD 207.8/4.1' in plain
    eff = _effective(law='gradient')
    provide_design_model(tmp_path, [], eff)
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'nodes': eff}))
    assert command.main(['--config', str(params)] + args) == 0
    from_file = capsys.readouterr().out
    assert f'model file {tmp_path / "design_model.yaml"}' in from_file

    def figures(text):
        return [line.split(':', 1)[1] for line in text.splitlines()
                if line.startswith(('design model (', 'true model ('))]
    assert len(figures(plain)) == 2 and figures(plain) == figures(from_file)
