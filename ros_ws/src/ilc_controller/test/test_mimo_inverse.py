"""The MIMO inverse law (ilc_controller.laws.mimo_inverse): its step against the dense
lifted inverse, convergence on the coupled gantry and on the quadruple tank (a model
file of a plant the project did not write), and the models it refuses.
"""

import dataclasses

import numpy as np
import pytest

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_controller.laws import (LAWS, MIMO_LAWS, MimoInverseSettings, make_law,
                                 model_from_file)
from ilc_controller.pd import PDController
from ilc_model.mimo_model import MimoModel, coupled_closed_loop
from ilc_model.multi_axis import MultiAxisSimulation
from ilc_model.simulation import SliderSimulation
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_testing.law_helpers import quadruple_tank

DT = 1e-3
PD = ((623.3, 12.84), (207.8, 4.10))
EXACT = MimoInverseSettings(gain=1.0, q_cutoff_hz=0.0)


def _gantry(coupling: float = 0.07) -> MultiAxisSimulation:
    x = dataclasses.replace(RigidParams(), mass_kg=0.9, viscous_friction_ns_per_m=6.0,
                            coulomb_friction_n=0.0)
    y = dataclasses.replace(RigidParams(), coulomb_friction_n=0.0)
    sims = [SliderSimulation(LinearFrictionPlant.rigid(p), DT, joint_index=j)
            for j, p in enumerate((x, y))]
    return MultiAxisSimulation(sims, ['x', 'y'], [0.0, coupling, coupling, 0.0])


def _gantry_model() -> MimoModel:
    return coupled_closed_loop(_gantry(), [g[0] for g in PD], [g[1] for g in PD])


@pytest.fixture
def tank(tmp_path):
    def write(minimum_phase: bool = True):
        path = tmp_path / f'tank_{minimum_phase}.yaml'
        path.write_text(quadruple_tank(minimum_phase))
        return path
    return write


def _dense_step(model: MimoModel, e: np.ndarray) -> np.ndarray:
    """The minimum-norm solution of the lifted P δ = e (numpy lstsq)."""
    n = e.shape[1]
    return np.linalg.lstsq(model.lifted(n), e.ravel(), rcond=None)[0].reshape(e.shape)


@pytest.mark.parametrize('which', ['gantry', 'tank'])
def test_the_step_is_the_dense_lifted_inverse(which, tank) -> None:
    if which == 'gantry':
        model, dt, n = _gantry_model(), DT, 80
    else:
        model, dt, n = model_from_file('mimo_inverse', tank(), 1.0), 1.0, 60
    rng = np.random.default_rng(5)
    e = 1e-3 * rng.standard_normal((2, n))
    du = 0.1 * rng.standard_normal((2, n))
    law = make_law('mimo_inverse', EXACT, model, dt)
    assert law.inverse.delay == 1
    got = law.update(du, {'e': e}) - du
    want = _dense_step(model, e)
    assert np.max(np.abs(want)) > 0.0
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    # and it inverts: P δ = e on the samples a δ can reach (1 … N−1)
    np.testing.assert_allclose(model.forward(got)[:, 1:], e[:, 1:], rtol=0, atol=1e-12)


def test_it_converges_on_the_coupled_gantry_in_a_few_iterations() -> None:
    """The numpy closed loop of the coupled gantry (PDs closed, 2 N step at 8 s):
    both joints below 2e-6 m (1e-3 of the PD trial's) from the first update on, with the
    default 100 Hz Q and γ = 1.
    """
    from trajectory_server.profiles import printer_profile
    sim = _gantry()
    ref_x = printer_profile(dt=DT, duration_s=3.0)
    ref_y = printer_profile(dt=DT, duration_s=3.0, stroke_m=-0.05)
    ref = type('Ref', (), {'dt': DT, 'position': np.vstack([ref_x.position, ref_y.position]),
                           'velocity': np.vstack([ref_x.velocity, ref_y.velocity]),
                           'acceleration': np.vstack([ref_x.acceleration,
                                                      ref_y.acceleration])})()
    pds = [PDController(kp, kd) for kp, kd in PD]
    law = make_law('mimo_inverse', MimoInverseSettings(gain=1.0), _gantry_model(), DT)
    du = np.zeros_like(ref.position)
    peaks = []
    for k in range(4):
        sig = simulate_closed_loop(sim, ref, pds, du, trial=k, joint_names=['x', 'y'])
        peaks.append(np.max(np.abs(sig['e']), axis=1))
        du = law.update(du, sig)
    print(peaks)
    assert np.all(peaks[0] > 1e-3)
    assert all(np.all(p < 2e-6) and np.all(p < 1e-3 * peaks[0]) for p in peaks[1:])


def test_it_converges_on_the_minimum_phase_quadruple_tank(tank) -> None:
    model = model_from_file('mimo_inverse', tank(), 1.0)
    assert model.joint_names == ('tank_1', 'tank_2')
    t = np.arange(400.0)
    r = np.vstack([np.clip(t / 200.0, 0, 1) ** 2, 0.5 * np.sin(np.pi * t / 400.0) ** 2])
    law = make_law('mimo_inverse', MimoInverseSettings(gain=0.8, q_cutoff_hz=0.0), model, 1.0)
    du = np.zeros_like(r)
    peaks = []
    for _ in range(6):
        e = r - model.forward(du)
        peaks.append(float(np.max(np.abs(e[:, 1:]))))
        du = law.update(du, {'e': e})
    assert all(b < 0.3 * a for a, b in zip(peaks, peaks[1:])), peaks
    assert peaks[-1] < 1e-3 * peaks[0]


def test_the_non_minimum_phase_tank_is_refused_naming_its_zero(tank) -> None:
    model = model_from_file('mimo_inverse', tank(minimum_phase=False), 1.0)
    with pytest.raises(ValueError, match=r'outside the unit circle \(1\.0128') as exc:
        make_law('mimo_inverse', MimoInverseSettings(q_cutoff_hz=0.0), model, 1.0)
    assert '\n' not in str(exc.value)


def test_models_without_an_exact_inverse_are_refused(tank) -> None:
    rng = np.random.default_rng(2)
    a = 0.5 * np.eye(3)
    with pytest.raises(ValueError, match='square'):
        make_law('mimo_inverse', EXACT, MimoModel(a, rng.standard_normal((3, 2)),
                                                  rng.standard_normal((3, 3)), 0.0, DT), DT)
    # joint 2 has one more sample of delay: H_1 = C B is singular
    b = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    c = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    a = np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 1.0], [0.0, 0.0, 0.5]])
    with pytest.raises(ValueError, match='singular'):
        make_law('mimo_inverse', EXACT, MimoModel(a, b, c, 0.0, DT), DT)
    with pytest.raises(ValueError, match='Nyquist'):
        make_law('mimo_inverse', MimoInverseSettings(), model_from_file('mimo_inverse', tank(),
                                                                         1.0), 1.0)
    with pytest.raises(ValueError, match='mimo_plant'):
        model_from_file('norm_optimal', tank(), 1.0)


def test_it_is_a_mimo_law_with_its_settings() -> None:
    assert 'mimo_inverse' in LAWS and 'mimo_inverse' in MIMO_LAWS
    with pytest.raises(ValueError, match='gain'):
        MimoInverseSettings(gain=2.0)


@pytest.mark.parametrize('name', ['mimo_inverse', 'mimo_norm_optimal'])
def test_the_coupled_lifted_verdict_is_the_dense_iteration(name) -> None:
    """law_convergence.coupled_law_prediction against the dense Δu iteration on the
    coupled gantry model: M = I − γ P⁺ P (the inverse, no Q) and M = I − (PᵀQP + S)⁻¹PᵀQP
    (norm-optimal), on the samples that are not dead.
    """
    from ilc_controller.law_convergence import coupled_law_prediction
    from ilc_controller.laws import MimoNormOptimalSettings
    model, n = _gantry_model(), 30
    p = model.lifted(n)
    if name == 'mimo_inverse':
        law = make_law(name, MimoInverseSettings(gain=0.6, q_cutoff_hz=0.0), model, DT)
        m = np.eye(2 * n) - 0.6 * np.linalg.pinv(p) @ p
    else:
        s = MimoNormOptimalSettings(error_weight=1e8)
        law = make_law(name, s, model, DT)
        m = np.eye(2 * n) - np.linalg.solve(s.error_weight * p.T @ p + np.eye(2 * n),
                                             s.error_weight * p.T @ p)
    pred, dead = coupled_law_prediction(law, model, n)
    keep = [i * n + t for i in range(2) for t in range(n - dead)]
    mo = m[np.ix_(keep, keep)]
    assert dead == 1
    assert pred.rho == pytest.approx(float(np.max(np.abs(np.linalg.eigvals(mo)))), rel=1e-9)
    assert pred.sigma == pytest.approx(float(np.linalg.norm(mo, 2)), rel=1e-9)
    assert pred.verdict == 'monotonic'
    if name == 'mimo_inverse':
        assert pred.rho == pytest.approx(0.4, rel=1e-9)


def test_the_one_joint_readers_refuse_a_mimo_plant_file_in_one_line(tank) -> None:
    from types import SimpleNamespace

    from ilc_controller.offline_loop import load_loop as offline_loop
    from ilc_model.model_file import load_loop
    ref = SimpleNamespace(dt=1.0, position=np.zeros(10))
    for read in (lambda p: load_loop(p, 1.0), lambda p: offline_loop(p, ref)):
        with pytest.raises(ValueError, match=r'MIMO plant \(mimo_plant\)') as exc:
            read(tank())
        assert '\n' not in str(exc.value)
