"""Gradient (adjoint) ILC: Pᵀ as the model run backwards against the dense Pᵀ, and a
step β from the model's norm that makes the error fall monotonically.
"""
from __future__ import annotations

import numpy as np
import pytest

from ilc_controller.laws import GradientILC, GradientSettings
from ilc_model.pd_loop import closed_loop_lti, closed_loop_ltv
from ilc_testing.law_helpers import exact_model_norms
from ilc_model.slider import LinearFrictionPlant

DT = 1e-3


@pytest.mark.parametrize('kind', ['lti', 'ltv'])
def test_adjoint_equals_dense_transpose(kind):
    plant = LinearFrictionPlant.flexible()
    n = 150
    rng = np.random.default_rng(0)
    model = (closed_loop_lti(plant, DT, 207.8, 4.1) if kind == 'lti' else
             closed_loop_ltv(plant, DT, 207.8, 4.1, 0.01 * rng.standard_normal(n)))
    p = model.lifted(n)
    assert np.allclose(np.triu(p, 1), 0.0)                  # causal
    e = rng.standard_normal(n)
    ref = p.T @ e
    assert np.max(np.abs(model.adjoint(e) - ref)) <= 1e-10 * np.max(np.abs(ref))
    sigma = np.linalg.norm(p, 2)
    est = model.operator_norm(n, 200)
    assert est <= sigma * (1 + 1e-12) and est > 0.99 * sigma
    if kind == 'lti':
        assert model.hinf_norm() >= sigma * (1 - 1e-9)


def test_monotonic_for_the_exact_model_and_beta_below_the_bound():
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.1)
    n = 400
    law = GradientILC(GradientSettings(step_fraction=0.9), model, DT)
    t = np.arange(n) * DT
    d = 1e-3 * (1 - np.cos(2 * np.pi * 3 * t))
    norms, _ = exact_model_norms(law, model, d, 15)
    sigma = np.linalg.norm(model.lifted(n), 2)
    assert law.beta < 2.0 / sigma ** 2
    assert np.all(np.diff(norms) < 0.0)
    assert norms[-1] < 0.5 * norms[0]


@pytest.mark.parametrize('kwargs, field', [({'step_fraction': 1.0}, 'step_fraction'),
                                           ({'step_fraction': 0.0}, 'step_fraction'),
                                           ({'power_iterations': 0}, 'power_iterations')])
def test_bad_settings(kwargs, field):
    with pytest.raises(ValueError, match=f'GradientSettings.{field}'):
        GradientSettings(**kwargs)


def test_analysis_of_the_gradient_law_is_i_minus_beta_ptp():
    from ilc_controller.law_convergence import analyze_law, lifted_law_matrix
    model = closed_loop_lti(LinearFrictionPlant.rigid(), DT, 207.8, 4.1)
    n = 100
    law = GradientILC(GradientSettings(step_fraction=0.9), model, DT)
    p = model.lifted(n)
    law.update(np.zeros(n), {'e': np.zeros(n)})
    m = lifted_law_matrix(law, p)
    np.testing.assert_allclose(m, np.eye(n) - law.beta * p.T @ p, atol=1e-12)
    rep = analyze_law(law, model, None, n)
    assert rep.dead == 1 and rep.design.verdict in ('monotonic', 'non-expansive (slow)')
    assert rep.design.sigma <= 1.0 + 1e-9
