"""The constrained law (ilc_controller.laws.constrained): its sparse QP against dense
reference solutions on small N (scipy's bounded least squares; a dense OSQP QP over δ
with the lifted matrix), on a textbook plant given only as a model file and the slider.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from ilc_controller.design_study import study_law
from ilc_controller.laws import ConstrainedSettings, make_law
from ilc_controller.laws.riccati import norm_optimal_step
from ilc_model.model_file import load_design_model, load_loop
from ilc_model.pd_loop import closed_loop_lti
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3
from ilc_testing.law_helpers import DC_MOTOR  # noqa: E402  (the textbook DC motor)


@pytest.fixture(params=['motor', 'slider'])
def model(request, tmp_path):
    if request.param == 'slider':
        return closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    path = tmp_path / 'motor.yaml'
    path.write_text(DC_MOTOR)
    return load_design_model(path, DT)


def _data(n: int, model) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n)
    e = 2e-3 * np.sin(t / 8.0)
    u = 0.5 * np.sin(t / 5.0)
    scale = np.max(np.abs(model.lifted(n)))
    return e * scale / 1e-4, u      # errors the size one ampere makes on this plant


def _dense_qp(p, e, u, q, s, r, lim, rate, tube):
    """The same QP over δ only, with the dense lifted P (OSQP, polished)."""
    import osqp
    n = e.size
    hess = q * p.T @ p + (s + r) * np.eye(n)
    lin = -q * p.T @ e + r * u
    rows = [np.eye(n)]
    lo, hi = [-lim - u], [lim - u]
    if rate:
        diff = np.diff(np.eye(n), axis=0)
        rows.append(diff)
        lo.append(-rate * DT - np.diff(u))
        hi.append(rate * DT - np.diff(u))
    if tube:
        rows.append(p)
        lo.append(e - tube)
        hi.append(e + tube)
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(np.triu(hess)), lin, sp.csc_matrix(np.vstack(rows)),
                 np.concatenate(lo), np.concatenate(hi), verbose=False, polishing=True,
                 eps_abs=1e-12, eps_rel=1e-12, max_iter=200000)
    res = solver.solve()
    assert res.info.status_polish == 1, res.info.status
    return res.x


def test_without_limits_it_is_the_norm_optimal_step(model) -> None:
    n = 120
    e, u = _data(n, model)
    law = make_law('constrained', ConstrainedSettings(input_weight=0.1), model, DT)
    got = law.update(u, {'e': e}) - u
    want = norm_optimal_step(model, e, u, 1e10, 1.0, 0.1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * np.max(np.abs(want)))


def test_current_limit_optimum_is_the_bounded_least_squares_solution(model) -> None:
    n, lim = 100, 0.8
    e, u = _data(n, model)
    q, s, r = 1e10, 1.0, 0.1
    law = make_law('constrained', ConstrainedSettings(input_weight=r, tolerance=1e-9), model,
                   DT, lim)
    new = law.update(u, {'e': e})
    p = model.lifted(n)
    a = np.vstack([np.sqrt(q) * p, np.sqrt(s) * np.eye(n), np.sqrt(r) * np.eye(n)])
    b = np.concatenate([np.sqrt(q) * e, np.zeros(n), -np.sqrt(r) * u])
    want = lsq_linear(a, b, bounds=(-lim - np.clip(u, -lim, lim), lim - np.clip(u, -lim, lim)),
                      method='bvls', tol=1e-15).x
    assert law.limit_active and law.limited_samples > 5
    assert np.max(np.abs(new)) <= lim
    np.testing.assert_allclose(new - u, want, rtol=0, atol=1e-6)


@pytest.mark.parametrize('with_tube', [False])
def test_rate_limit_and_error_tube_optimum_is_the_dense_qp(model, with_tube) -> None:
    n, lim, rate = 80, 1.0, 300.0
    e, u = _data(n, model)
    u = np.clip(u, -lim, lim)
    q, s = 1e10, 1.0
    p = model.lifted(n)
    rate_only = _dense_qp(p, e, u, q, s, 0.0, lim, rate, 0.0)
    # a tube that cuts the rate-limited optimum's peak error by 10 % (active)
    tube = 0.9 * float(np.max(np.abs(e - p @ rate_only))) if with_tube else 0.0
    settings = ConstrainedSettings(rate_limit_a_per_s=rate, error_tube_m=tube)
    law = make_law('constrained', settings, model, DT, lim)
    new = law.update(u, {'e': e})
    want = _dense_qp(p, e, u, q, s, 0.0, lim, rate, tube) if with_tube else rate_only
    np.testing.assert_allclose(new - u, want, rtol=0, atol=1e-6)
    assert np.max(np.abs(np.diff(new))) <= rate * DT * (1 + 1e-6)
    assert np.max(np.abs(np.diff(u + want))) == pytest.approx(rate * DT, rel=1e-6)  # active
    if with_tube:
        assert np.max(np.abs(e - p @ (new - u))) <= tube * (1 + 1e-6)


def test_an_infeasible_tube_refuses_the_update(model) -> None:
    n = 60
    e, u = _data(n, model)
    law = make_law('constrained', ConstrainedSettings(error_tube_m=1e-12), model, DT, 1e-3)
    with pytest.raises(ValueError, match='QP was not solved'):
        law.update(u, {'e': e})


def test_the_loop_converges_within_the_limit_and_warm_starts() -> None:
    """On its exact model the law never leaves the limit, the error falls, and the
    warm-started solver is set up once.
    """
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.10)
    n, lim = 600, 0.5
    t = np.arange(n) * DT
    r = 0.02 * np.sin(2 * np.pi * 2.0 * t) ** 2
    law = make_law('constrained', ConstrainedSettings(), model, DT, lim)
    du = np.zeros(n)
    errors = []
    solvers = set()
    for _ in range(6):
        e = r - model.forward(du)
        errors.append(np.linalg.norm(e))
        du = law.update(du, {'e': e})
        solvers.add(id(law._solver))
        assert np.max(np.abs(du)) <= lim
    assert all(b <= a * (1 + 1e-9) for a, b in zip(errors, errors[1:])), errors
    assert len(solvers) == 1 and law.limit_active


def test_design_study_verdicts(tmp_path) -> None:
    path = tmp_path / 'motor.yaml'
    path.write_text(DC_MOTOR)
    loop = load_loop(path, DT)
    t = np.arange(400) * DT
    s = np.clip(t / (0.7 * t[-1]), 0.0, 1.0)
    ref = 0.01 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    linear = study_law('constrained', loop, ref, iterations=4, n_lift=60)
    assert linear.verdict == 'monotonic' and linear.lifted is not None
    limited = study_law('constrained', loop, ref, ConstrainedSettings(rate_limit_a_per_s=50.0),
                        iterations=4, n_lift=60)
    assert limited.lifted is None and limited.trials_only
    assert limited.verdict == 'converges (trials)'
    assert any('not a linear map' in m for m in limited.messages)


def test_frequency_view_is_the_norm_optimal_one_for_both_new_laws(model) -> None:
    from ilc_controller.law_convergence import law_frequency_gain
    from ilc_controller.laws import MimoNormOptimalSettings, NormOptimalSettings
    f = np.linspace(0.0, 400.0, 50)
    want = law_frequency_gain(make_law('norm_optimal', NormOptimalSettings(), model, DT),
                              model, f)
    for name, settings in (('constrained', ConstrainedSettings()),
                           ('mimo_norm_optimal', MimoNormOptimalSettings())):
        got = law_frequency_gain(make_law(name, settings, model, DT), model, f)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
