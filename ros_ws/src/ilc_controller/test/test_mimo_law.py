"""The MIMO model (ilc_model.mimo_model) and the MIMO norm-optimal law against dense
solutions, the per-joint law and the coupled plant simulation.
"""

import dataclasses

import numpy as np
import pytest

from ilc_controller.laws import MimoNormOptimalSettings, NormOptimalSettings, make_law
from ilc_controller.laws.mimo_norm_optimal import MimoNormOptimalILC, MimoRiccati
from ilc_controller.laws.riccati import norm_optimal_step
from ilc_model.mimo_model import MimoModel, coupled_closed_loop
from ilc_model.model_file import load_design_model
from ilc_model.multi_axis import MultiAxisSimulation
from ilc_model.pd_loop import closed_loop_lti
from ilc_model.simulation import SliderSimulation
from ilc_model.slider import LinearFrictionPlant, RigidParams

DT = 1e-3
PD = ((623.3, 12.84), (207.8, 4.10))
from ilc_testing.law_helpers import DC_MOTOR  # noqa: E402  (the textbook DC motor)


def _random_mimo(seed: int = 3) -> MimoModel:
    """A stable 5-state, 2-input, 3-output model with a direct feedthrough."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((5, 5))
    a *= 0.95 / max(abs(np.linalg.eigvals(a)))
    return MimoModel(a, rng.standard_normal((5, 2)), rng.standard_normal((3, 5)),
                     0.3 * rng.standard_normal((3, 2)), 0.01, name='random')


def _gantry(coupling: float, coulomb: float = 0.0) -> MultiAxisSimulation:
    x = dataclasses.replace(RigidParams(), mass_kg=0.9, viscous_friction_ns_per_m=6.0,
                            coulomb_friction_n=coulomb)
    y = dataclasses.replace(RigidParams(), coulomb_friction_n=coulomb)
    sims = [SliderSimulation(LinearFrictionPlant.rigid(p), DT, joint_index=j)
            for j, p in enumerate((x, y))]
    return MultiAxisSimulation(sims, ['x', 'y'], [0.0, coupling, coupling, 0.0])


def _dense(p: np.ndarray, e: np.ndarray, u: np.ndarray, q, s, r) -> np.ndarray:
    n = e.shape[1]
    qm = np.kron(np.diag(np.broadcast_to(q, (e.shape[0],))), np.eye(n))
    sm = np.kron(np.diag(np.broadcast_to(s, (u.shape[0],))), np.eye(n))
    rm = np.kron(np.diag(np.broadcast_to(r, (u.shape[0],))), np.eye(n))
    x = np.linalg.solve(p.T @ qm @ p + sm + rm, p.T @ qm @ e.ravel() - rm @ u.ravel())
    return x.reshape(u.shape)


def test_forward_and_adjoint_are_the_lifted_map_and_its_transpose() -> None:
    m = _random_mimo()
    n = 40
    p = m.lifted(n)
    rng = np.random.default_rng(0)
    u, e = rng.standard_normal((2, n)), rng.standard_normal((3, n))
    np.testing.assert_allclose(m.forward(u).ravel(), p @ u.ravel(), atol=1e-12)
    np.testing.assert_allclose(m.adjoint(e).ravel(), p.T @ e.ravel(), atol=1e-12)


@pytest.mark.parametrize('model', ['random', 'gantry'])
def test_riccati_solution_is_the_dense_optimum_with_per_joint_weights(model) -> None:
    m = _random_mimo() if model == 'random' else coupled_closed_loop(
        _gantry(0.07), [g[0] for g in PD], [g[1] for g in PD])
    n = 400          # longer than the Riccati tail: the modal head runs too
    rng = np.random.default_rng(1)
    e = 1e-3 * rng.standard_normal((m.n_outputs, n))
    u = rng.standard_normal((m.n_inputs, n))
    q = 1e6 * (1.0 + np.arange(m.n_outputs))
    s, r = np.array([1.0, 3.0]), np.array([0.2, 0.0])
    ric = MimoRiccati(m, q, s, r)
    want = _dense(m.lifted(n), e, u, q, s, r)
    np.testing.assert_allclose(ric.solve(e, u), want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    assert ric._riccati_tail()[0].shape[0] < n


def test_decoupled_model_gives_the_per_joint_norm_optimal_steps() -> None:
    m = coupled_closed_loop(_gantry(0.0), [g[0] for g in PD], [g[1] for g in PD])
    n = 2000
    rng = np.random.default_rng(2)
    e, u = 1e-3 * rng.standard_normal((2, n)), rng.standard_normal((2, n))
    got = MimoRiccati(m, 1e10, 1.0, 0.1).solve(e, u)
    for j, p in enumerate((dataclasses.replace(RigidParams(), mass_kg=0.9,
                                               viscous_friction_ns_per_m=6.0), RigidParams())):
        siso = closed_loop_lti(LinearFrictionPlant.rigid(p), DT, *PD[j])
        want = norm_optimal_step(siso, e[j], u[j], 1e10, 1.0, 0.1)
        np.testing.assert_allclose(got[j], want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_coupled_model_predicts_the_coupled_simulation() -> None:
    """Δu → y of the gantry simulation (no friction, no noise, r = 0) is the model's."""
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.pd import PDController
    from types import SimpleNamespace
    sim = _gantry(0.07)
    m = coupled_closed_loop(sim, [g[0] for g in PD], [g[1] for g in PD])
    n = 600
    zero = np.zeros((2, n))
    ref = SimpleNamespace(dt=DT, position=zero, velocity=zero, acceleration=zero)
    du = np.vstack([np.sin(np.arange(n) / 30.0), 0.5 * np.cos(np.arange(n) / 17.0)])
    sig = simulate_closed_loop(sim, ref, [PDController(*g) for g in PD], du, trial=1,
                               joint_names=['x', 'y'])
    want = m.forward(du)
    np.testing.assert_allclose(sig['y'], want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    # the coupling matters: joint y moves by a share of x's force
    uncoupled = coupled_closed_loop(_gantry(0.0), [g[0] for g in PD], [g[1] for g in PD])
    assert np.max(np.abs(uncoupled.forward(du)[1] - want[1])) > 0.02 * np.max(np.abs(want[1]))


def test_mimo_law_on_its_exact_model_reaches_1e_minus_6_in_five_iterations() -> None:
    m = coupled_closed_loop(_gantry(0.07), [g[0] for g in PD], [g[1] for g in PD])
    from trajectory_server.profiles import printer_profile
    r = np.vstack([printer_profile(dt=DT, duration_s=3.0).position,
                   printer_profile(dt=DT, duration_s=3.0, stroke_m=-0.05).position])
    n = r.shape[1]
    law = MimoNormOptimalILC(MimoNormOptimalSettings(), m, DT, joint_error_scale=[1.0, 2.0])
    du = np.zeros((2, n))
    norms = []
    for _ in range(5):
        e = r - m.forward(du)
        norms.append(np.linalg.norm(e))
        du = law.update(du, {'e': e})
    assert all(b < a for a, b in zip(norms, norms[1:])), norms
    assert np.max(np.abs(r - m.forward(du))) < 1e-6


def test_one_joint_mimo_law_is_the_lti_norm_optimal_law(tmp_path) -> None:
    path = tmp_path / 'motor.yaml'
    path.write_text(DC_MOTOR)
    model = load_design_model(path, DT)
    n = 800
    rng = np.random.default_rng(4)
    trial = {'e': 1e-3 * rng.standard_normal(n)}
    du = 0.1 * rng.standard_normal(n)
    mimo = make_law('mimo_norm_optimal', MimoNormOptimalSettings(), model, DT, 5.0)
    siso = make_law('norm_optimal', NormOptimalSettings(), model, DT, 5.0)
    got, want = mimo.update(du, trial), siso.update(du, trial)
    assert got.shape == (n,)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_bad_inputs_are_refused() -> None:
    m = _random_mimo()
    with pytest.raises(ValueError, match='needs a MimoModel'):
        MimoNormOptimalILC(MimoNormOptimalSettings(), object(), 0.01)
    with pytest.raises(ValueError, match='sample time'):
        MimoNormOptimalILC(MimoNormOptimalSettings(), m, 0.02)
    law = MimoNormOptimalILC(MimoNormOptimalSettings(), m, 0.01)
    with pytest.raises(ValueError, match='expected'):
        law.update(np.zeros((3, 10)), {'e': np.zeros((3, 10))})
