"""Design models from a user's YAML file: a discrete second-order plant with and
without a feedback controller, through python-control, into the laws; bad files.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

pytest.importorskip('control')

from ilc_controller.laws import NormOptimalSettings, make_law  # noqa: E402
from ilc_model.model_file import ModelFileError, load_design_model  # noqa: E402
from ilc_testing.law_helpers import exact_model_norms  # noqa: E402

DT = 1e-3
# a mass on a damper, ZOH at 1 ms: x = [position, velocity]
PLANT = {'a': [[1.0, 0.000995], [0.0, 0.990]], 'b': [[9.5e-6], [0.019]],
         'c': [[1.0, 0.0]], 'd': [[0.0]], 'dt': DT}
PD = {'num': [2000.0, -1900.0], 'den': [1.0, 0.0], 'dt': DT}     # Kp + Kd (1 − z⁻¹)/dt


def _write(tmp_path, doc) -> str:
    path = tmp_path / 'model.yaml'
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_plant_without_controller_is_the_plant(tmp_path):
    m = load_design_model(_write(tmp_path, {'plant': {
        'a': [[0.9, 0.05], [0.0, 0.8]], 'b': [[0.0], [1.0]], 'c': [[1.0, 0.0]],
        'd': [[0.0]], 'dt': DT}}), DT)
    u = np.random.default_rng(0).standard_normal(50)
    x = np.zeros(2)
    y = []
    for un in u:                                   # the user's recursion, by hand
        y.append(x[0])
        x = np.array([[0.9, 0.05], [0.0, 0.8]]) @ x + np.array([0.0, 1.0]) * un
    np.testing.assert_allclose(m.forward(u), y, rtol=1e-12, atol=1e-14)


def test_plant_with_controller_closes_the_loop(tmp_path):
    m = load_design_model(_write(tmp_path, {'plant': PLANT, 'controller': PD}), DT)
    assert m.stable()
    # closed loop by hand: u_n = C e_n + Δu_n, C = 2000 − 1900 z⁻¹ on e = −y
    a, b, c = np.array(PLANT['a']), np.array(PLANT['b'])[:, 0], np.array(PLANT['c'])[0]
    du = np.random.default_rng(1).standard_normal(300)
    x = np.zeros(2)
    y_prev = 0.0
    y = []
    for dun in du:
        yn = c @ x
        u = 2000.0 * (-yn) - 1900.0 * (-y_prev) + dun
        y.append(yn)
        y_prev = yn
        x = a @ x + b * u
    np.testing.assert_allclose(m.forward(du), y, rtol=1e-9, atol=1e-12 * np.max(np.abs(y)))
    law = make_law('norm_optimal', NormOptimalSettings(1e10, 1.0), m, DT)
    d = 1e-3 * np.sin(np.arange(300) * 0.05)
    norms, _ = exact_model_norms(law, m, d, 6)
    assert np.all(np.diff(norms) < 0)


def test_continuous_transfer_function_is_discretised(tmp_path):
    # 1/(m s² + c s) with m = 0.3 kg, c = 3 N·s/m, closed by Kp = 200 A/m (km = 1)
    m = load_design_model(_write(tmp_path, {'plant': {'num': [1.0], 'den': [0.3, 3.0, 0.0]},
                                            'controller': {'num': [200.0], 'den': [1.0]}}),
                          DT)
    assert not m.ltv and m.dt == DT and m.stable()
    assert m.forward(np.ones(20000))[-1] == pytest.approx(1 / 200.0, rel=1e-6)   # DC: 1/Kp


@pytest.mark.parametrize('doc, match', [
    ({'plant': {**PLANT, 'b': [[1.0, 0.0]]}}, r'b must have shape \(2, 1\)'),
    ({'plant': {**PLANT, 'a': [[1.0, float('nan')], [0.0, 1.0]]}}, 'non-finite'),
    ({'plant': {**PLANT, 'dt': 0.002}}, 'differs from the trial sample time'),
    ({'plant': {**PLANT, 'a': [[1.0, 0.001], [0.0, 1.01]]}}, 'not stable'),
    ({'plant': PLANT, 'controller': {'num': [-2000.0], 'den': [1.0], 'dt': DT}}, 'not stable'),
    ({'plant': {**PLANT, 'e': 1}}, 'unknown keys'),
    ({'plnt': PLANT}, 'unknown keys'),
    ({'plant': {'num': [1.0, 2.0, 3.0], 'den': [1.0, 0.5]}}, 'improper'),
    ({'plant': {'a': [[0.5]]}}, 'missing'),
])
def test_bad_model_files(tmp_path, doc, match):
    with pytest.raises(ModelFileError, match=match):
        load_design_model(_write(tmp_path, doc), DT)


def test_missing_file(tmp_path):
    with pytest.raises(ModelFileError, match='cannot read'):
        load_design_model(tmp_path / 'nope.yaml', DT)


@pytest.mark.parametrize('with_controller', [False, True], ids=['plant only', 'plant + PD'])
@pytest.mark.parametrize('law', ['norm_optimal', 'gradient', 'inverse'])
def test_user_second_order_model_through_the_analysis_and_each_law(tmp_path, law,
                                                                   with_controller):
    from ilc_controller.law_convergence import analyze_law
    from ilc_controller.laws import LAW_SETTINGS
    # plant only: a stable second-order plant (damped mass on a spring), no feedback
    stable_plant = {'a': [[0.999, 0.000995], [-1.0, 0.990]], 'b': [[9.5e-6], [0.019]],
                    'c': [[1.0, 0.0]], 'd': [[0.0]], 'dt': DT}
    doc = {'plant': PLANT, 'controller': PD} if with_controller else {'plant': stable_plant}
    model = load_design_model(_write(tmp_path, doc), DT)
    lw = make_law(law, LAW_SETTINGS[law](), model, DT)
    rep = analyze_law(lw, model, model, 120)
    assert rep.design.verdict != 'divergent' and rep.true.rho == pytest.approx(rep.design.rho)
    d = 1e-3 * np.sin(np.arange(400) * 0.02) ** 2
    norms, _ = exact_model_norms(lw, model, d, 5)
    assert norms[-1] < norms[0]
    if law != 'inverse':                    # no Q-filter: the error norm falls every trial
        assert np.all(np.diff(norms) < 0)


# ---------------------------------------------------------- pickled python-control models
def _same_model(a, b):
    for key in ('a', 'b', 'c'):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=0, atol=1e-12)
    assert abs(float(a.d) - float(b.d)) <= 1e-12 and a.dt == b.dt


def _ss(section):
    import control
    return control.ss(section['a'], section['b'], section['c'], section['d'], section['dt'])


CONT_PLANT = {'num': [5.7], 'den': [0.3, 3.0, 0.0]}          # km/(m s² + d s), continuous
CONT_PD = {'num': [4.1, 207.8], 'den': [1.0]}                 # Kd s + Kp (ideal, for the test)


@pytest.mark.parametrize('case', ['discrete ss + tf', 'continuous tf + tf'])
def test_pickled_sections_give_the_yaml_model(tmp_path, case):
    import control
    from ilc_model.model_file import save_control_model
    if case == 'discrete ss + tf':
        plant, ctrl = PLANT, PD
        sys_p, sys_c = _ss(PLANT), control.tf(PD['num'], PD['den'], DT)
    else:
        plant, ctrl = CONT_PLANT, {'num': [207.8], 'den': [1.0]}
        sys_p, sys_c = control.tf(*CONT_PLANT.values()), control.tf([207.8], [1.0])
    from_yaml = load_design_model(_write(tmp_path, {'plant': plant, 'controller': ctrl}), DT)
    save_control_model(sys_p, tmp_path / 'plant.pkl')
    save_control_model(sys_c, tmp_path / 'pd.pickle')
    doc = {'plant': {'pickle': 'plant.pkl'}, 'controller': {'pickle': 'pd.pickle'}}
    (tmp_path / 'pickled.yaml').write_text(yaml.safe_dump(doc))
    from_pickle = load_design_model(tmp_path / 'pickled.yaml', DT)
    _same_model(from_pickle, from_yaml)


def test_a_pickle_file_alone_is_the_map_as_it_is(tmp_path):
    import pickle
    import control
    from ilc_model.model_file import save_control_model
    stable = {'a': [[0.9, 0.05], [0.0, 0.8]], 'b': [[0.0], [1.0]], 'c': [[1.0, 0.0]],
              'd': [[0.0]], 'dt': DT}
    from_yaml = load_design_model(_write(tmp_path, {'plant': stable}), DT)
    _same_model(load_design_model(save_control_model(_ss(stable), tmp_path / 'loop.pkl'), DT),
                from_yaml)
    # a TransferFunction pickled with the standard pickle (python-control can) reads too
    num, den = control.tfdata(control.tf(_ss(stable)))
    (tmp_path / 'tf.pickle').write_bytes(pickle.dumps(control.tf(num[0][0], den[0][0], DT)))
    m = load_design_model(tmp_path / 'tf.pickle', DT)
    u = np.random.default_rng(3).standard_normal(200)
    np.testing.assert_allclose(m.forward(u), from_yaml.forward(u), rtol=0, atol=1e-12)


def test_a_pickle_of_something_else_is_refused(tmp_path):
    import pickle
    import control
    (tmp_path / 'array.pkl').write_bytes(pickle.dumps(np.eye(2)))
    with pytest.raises(ModelFileError, match=r'holds a numpy.ndarray, not a control.StateSpace'):
        load_design_model(tmp_path / 'array.pkl', DT)
    (tmp_path / 'frd.pkl').write_bytes(b'not a pickle at all')
    with pytest.raises(ModelFileError, match='not a readable pickle'):
        load_design_model(tmp_path / 'frd.pkl', DT)
    mimo = control.tf([[[1.0], [1.0]]], [[[1.0, 0.5], [1.0, 0.5]]], DT)
    (tmp_path / 'mimo.pkl').write_bytes(pickle.dumps(mimo))
    with pytest.raises(ModelFileError, match='must be SISO'):
        load_design_model(tmp_path / 'mimo.pkl', DT)
    (tmp_path / 'nodt.pkl').write_bytes(pickle.dumps(control.tf([1.0], [1.0, 0.5], True)))
    with pytest.raises(ModelFileError, match='unspecified sample time'):
        load_design_model(tmp_path / 'nodt.pkl', DT)


class _Payload:
    """A pickle that would create a file when loaded (it names pathlib.Path.touch)."""

    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        from pathlib import Path
        return (Path.touch, (Path(self.target),))


def test_a_pickle_that_names_other_code_is_refused_before_it_runs(tmp_path):
    import pickle
    target = tmp_path / 'ran'
    (tmp_path / 'evil.pkl').write_bytes(pickle.dumps(_Payload(str(target))))
    with pytest.raises(ModelFileError, match=r'refused the pickle .*names pathlib'):
        load_design_model(tmp_path / 'evil.pkl', DT)
    assert not target.exists()
    doc = {'plant': {'pickle': 'evil.pkl'}}
    with pytest.raises(ModelFileError, match='refused the pickle'):
        load_design_model(_write(tmp_path, doc), DT)
    assert not target.exists()
    with pytest.raises(ModelFileError, match='beside pickle'):
        load_design_model(_write(tmp_path, {'plant': {'pickle': 'evil.pkl', 'dt': DT}}), DT)


def test_a_zpk_section_is_the_same_model_as_its_transfer_function(tmp_path) -> None:
    """Zeros / poles / gain (complex roots as [re, im]) give the transfer function's model;
    an unpaired complex root and more zeros than poles are refused.
    """
    zpk = tmp_path / 'zpk.yaml'
    zpk.write_text('plant:\n  zeros: [0.5]\n  poles: [[0.9, 0.1], [0.9, -0.1], 0.2]\n'
                   '  gain: 0.02\n  dt: 0.01\n')
    tf = tmp_path / 'tf.yaml'
    den = np.real(np.poly([0.9 + 0.1j, 0.9 - 0.1j, 0.2]))
    tf.write_text(f'plant:\n  num: [0.02, -0.01]\n  den: {den.tolist()}\n  dt: 0.01\n')
    a, b = load_design_model(zpk, 0.01), load_design_model(tf, 0.01)
    np.testing.assert_allclose(a.markov(50), b.markov(50), rtol=0, atol=1e-15)
    assert abs(a.markov(3)[2] - 0.02) < 1e-15          # relative degree 2: h_2 = gain
    for bad, match in (('zeros: [0.5]\n  poles: [[0.9, 0.1], 0.2]', 'conjugate pairs'),
                       ('zeros: [0.5, 0.1]\n  poles: [0.2]', 'improper'),
                       ('zeros: [.nan]\n  poles: [0.2]', 'finite')):
        path = tmp_path / 'bad.yaml'
        path.write_text(f'plant:\n  {bad}\n  gain: 1.0\n  dt: 0.01\n')
        with pytest.raises(ModelFileError, match=match):
            load_design_model(path, 0.01)
