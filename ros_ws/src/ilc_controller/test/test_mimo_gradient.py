"""The MIMO gradient law (ilc_controller.laws.mimo_gradient): its adjoint sweep against
the dense lifted step on small N, the coupled gantry model and a textbook plant given
only as a model file, monotonic convergence on the exact model, and the selection.
"""

import numpy as np
import pytest

from ilc_controller.laws import (LAWS, MIMO_LAWS, MimoGradientILC, MimoGradientSettings,
                                 make_law,
                                 multi_joint_refusal, settings_from_params)
from ilc_controller.learner_params import PARAMETERS
from ilc_model.mimo_model import MimoModel, coupled_closed_loop
from ilc_model.model_file import load_design_model
from ilc_model.multi_axis import MultiAxisSimulation
from ilc_model.simulation import SliderSimulation
from ilc_model.slider import LinearFrictionPlant

from ilc_testing.law_helpers import DC_MOTOR  # the textbook DC motor

DT = 1e-3


def _gantry() -> MimoModel:
    sims = [SliderSimulation(LinearFrictionPlant.rigid(), DT, joint_index=j) for j in (0, 1)]
    sim = MultiAxisSimulation(sims, ['x', 'y'], [0.0, 0.07, 0.07, 0.0])
    return coupled_closed_loop(sim, [623.3, 207.8], [12.84, 4.10])


def test_step_is_the_dense_lifted_gradient_with_joint_weights() -> None:
    model, n = _gantry(), 60
    q, s = np.array([1.0, 4.0]), np.array([2.0, 0.5])
    law = MimoGradientILC(MimoGradientSettings(), model, DT, joint_error_scale=q,
                          joint_change_scale=s)
    rng = np.random.default_rng(1)
    e, du = 1e-3 * rng.standard_normal((2, n)), 0.1 * rng.standard_normal((2, n))
    got = law.update(du, {'e': e}) - du
    p = model.lifted(n)                                   # (2n, 2n), blocks by channel
    want = law.beta * np.repeat(1.0 / s, n) * (p.T @ (np.repeat(q, n) * e.ravel()))
    np.testing.assert_allclose(got.ravel(), want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    # β within the monotonic bound of the weighted dense operator (the H∞ norm bounds it)
    w = np.sqrt(np.repeat(q, n))[:, None] * p / np.sqrt(np.repeat(s, n))[None, :]
    assert law.beta <= 2.0 * law.settings.step_fraction / np.linalg.norm(w, 2) ** 2


def test_one_joint_model_file_is_the_siso_gradient_step(tmp_path) -> None:
    path = tmp_path / 'motor.yaml'
    path.write_text(DC_MOTOR)
    model, n = load_design_model(path, DT), 80
    e = 1e-3 * np.sin(np.arange(n) / 7.0)
    law = make_law('mimo_gradient', MimoGradientSettings(), model, DT)
    got = law.update(np.zeros(n), {'e': e})
    want = law.beta * model.lifted(n).T @ e
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))


def test_error_falls_monotonically_on_the_exact_coupled_model() -> None:
    model, n = _gantry(), 400
    t = np.arange(n) * DT
    r = np.vstack([0.01 * np.sin(2 * np.pi * 3 * t) ** 2, 0.005 * np.sin(2 * np.pi * 2 * t)])
    law = make_law('mimo_gradient', MimoGradientSettings(step_fraction=0.9), model, DT)
    du, norms = np.zeros((2, n)), []
    for _ in range(8):
        e = r - model.forward(du)
        norms.append(np.linalg.norm(e))
        du = law.update(du, {'e': e})
    assert all(b < a for a, b in zip(norms, norms[1:])), norms
    assert norms[-1] < 0.9 * norms[0]


def test_selectable_like_the_other_laws() -> None:
    assert 'mimo_gradient' in LAWS and 'mimo_gradient' in MIMO_LAWS
    params = {spec.name: spec.default for spec in PARAMETERS}
    params['mimo_gradient_step_fraction'] = 0.3
    assert settings_from_params('mimo_gradient', params).step_fraction == 0.3
    assert 'coupled model file' in multi_joint_refusal('mimo_gradient', ['x', 'y'])
    assert multi_joint_refusal('mimo_gradient', ['x', 'y'], 'gantry.yaml') is None
    with pytest.raises(ValueError, match='needs MimoGradientSettings'):
        make_law('mimo_gradient', object(), _gantry(), DT)
