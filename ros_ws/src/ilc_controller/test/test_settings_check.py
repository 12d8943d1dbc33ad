"""ilc_controller.settings_check: each refusal with its bound and a value that works, the
model-free step bound against a simulated loop, the derived defaults.
"""
from __future__ import annotations

import numpy as np
import pytest
from ilc_controller.ilc import ILCSettings
from ilc_model.design_model import DesignModel
from ilc_controller.laws import InverseSettings, ModelFreeILC, ModelFreeSettings
from ilc_controller.settings_check import (PlantKnowledge, check_settings, derived_defaults,
                                           loop_bandwidth_hz, model_free_step_bound,
                                           relative_degree, suggested_q_cutoff_hz)

DT = 0.01   # the user's sample time [s]: Nyquist 50 Hz


def delayed_second_order(dt: float = DT) -> DesignModel:
    """The user's kind of model: a second-order plant with a one-sample delay, no
    feedback: y = z⁻¹ g(z) u, g(z) = (0.2 z + 0.05)/(z² − 1.6 z + 0.68) (poles 0.8 ± 0.2j,
    DC gain 3.125).
    """
    # states: x1, x2 of g (controllable form); x3 = g's output one sample late
    a = np.array([[1.6, -0.68, 0.0], [1.0, 0.0, 0.0], [0.2, 0.05, 0.0]])
    b = np.array([1.0, 0.0, 0.0])
    c = np.array([0.0, 0.0, 1.0])
    return DesignModel(a, b, c, 0.0, dt, name='user plant')


def first_order(dt: float = DT) -> DesignModel:
    """y_{n+1} = 0.5 y_n + 0.5 u_n: a low-pass with |P| largest (1) at DC."""
    return DesignModel(np.array([[0.5]]), np.array([1.0]), np.array([0.5]), 0.0, dt)


USER = PlantKnowledge(delayed_second_order(), has_feedback=False, where='model file user.yaml')


def lines(refusals: list) -> list[str]:
    return [r.line() for r in refusals]


def test_a_q_cutoff_at_or_above_nyquist_is_refused_with_a_cutoff_below_it() -> None:
    out = check_settings('inverse', InverseSettings(q_cutoff_hz=100.0), DT, 100, USER)
    assert len(out) == 1
    r = out[0]
    assert r.setting == 'ilc_learner.inverse_q_cutoff_hz'
    assert r.line().startswith('ilc_learner.inverse_q_cutoff_hz = 100 Hz must be below the '
                               'Nyquist frequency 50 Hz at dt = 0.01 s (try ')
    assert 0.0 < r.suggestion < 50.0
    assert check_settings('inverse', InverseSettings(q_cutoff_hz=r.suggestion), DT, 100,
                          USER) == []
    # at Nyquist exactly: refused; just below, or 0 (no Q-filter): accepted
    pd = check_settings('pd_type', ILCSettings(q_cutoff_hz=50.0, learning_signal='error'),
                        DT, 100, USER)
    assert [r.setting for r in pd] == ['ilc_learner.q_cutoff_hz']
    for ok in (49.9, 0.0):
        assert check_settings('pd_type', ILCSettings(q_cutoff_hz=ok, learning_signal='error'),
                              DT, 100, USER) == []


def test_the_suggested_q_cutoff_is_twice_the_bandwidth_capped_below_nyquist() -> None:
    model = delayed_second_order()
    bw = loop_bandwidth_hz(model)
    assert bw is not None and 0.0 < bw < 50.0
    # |P| at the bandwidth is 3 dB below its DC gain
    gain = np.abs(model.frequency_response(np.array([1e-4, bw])))
    assert gain[1] == pytest.approx(gain[0] / np.sqrt(2.0), rel=0.01)
    q, why = suggested_q_cutoff_hz(DT, model)
    assert q == pytest.approx(min(2.0 * bw, 20.0), rel=0.05) and 'bandwidth' in why
    # a fast loop (bandwidth 22 Hz): capped at 0.4 × Nyquist
    fast = DesignModel(np.array([[0.3]]), np.array([1.0]), np.array([0.7]), 0.0, DT)
    assert 2.0 * loop_bandwidth_hz(fast) > 20.0 == suggested_q_cutoff_hz(DT, fast)[0]
    # a wide-band loop (no 3 dB drop before Nyquist): 0.4 × Nyquist
    flat = DesignModel(np.array([[0.0]]), np.array([0.0]), np.array([0.0]), 1.0, DT)
    assert loop_bandwidth_hz(flat) is None
    assert suggested_q_cutoff_hz(DT, flat)[0] == 20.0 == suggested_q_cutoff_hz(DT)[0]


def _model_free_errors(model: DesignModel, beta: float, n: int, trials: int) -> list[float]:
    """‖e_k‖ of the model-free law run on the loop y = P(Δu): each update after its own
    excitation trial, as the orchestrator runs it.
    """
    rng = np.random.default_rng(1)
    r = np.sin(np.linspace(0.0, 3.0 * np.pi, n)) + 0.3 * rng.standard_normal(n)
    law = ModelFreeILC(ModelFreeSettings(step_size=beta, excitation_a=0.05), model.dt)
    du = np.zeros(n)
    norms = []
    for _ in range(trials):
        e = r - model.forward(du)
        norms.append(float(np.linalg.norm(e)))
        exc = law.excitation_input(du, {'e': e})
        law.set_excitation({'e': r - model.forward(exc)})
        du = law.update(du, {'e': e})
    return norms


def test_the_model_free_bound_splits_converging_from_diverging_steps() -> None:
    model, n = first_order(), 200
    bound, sigma = model_free_step_bound(model, n)
    assert bound == pytest.approx(2.0 / sigma ** 2)
    # the bound is tight on this horizon: the lifted P's largest singular value
    exact = float(np.linalg.svd(model.lifted(n), compute_uv=False)[0])
    assert sigma == pytest.approx(exact, rel=5e-3)
    below = _model_free_errors(model, 0.95 * bound, n, 150)
    assert all(b <= a * (1 + 1e-12) for a, b in zip(below, below[1:]))  # monotonic
    assert below[-1] < 0.5 * below[0]
    above = _model_free_errors(model, 1.05 * bound, n, 150)
    assert above[-1] > 100.0 * above[0]
    plant = PlantKnowledge(model, True)
    assert check_settings('model_free', ModelFreeSettings(step_size=0.95 * bound), DT, n,
                          plant) == []
    [r] = check_settings('model_free', ModelFreeSettings(step_size=1.05 * bound), DT, n, plant)
    assert r.setting == 'ilc_learner.model_free_step_size'
    assert f'stability bound 2/‖P‖² = {bound:.3g} A²/m²' in r.line()
    assert r.suggestion == pytest.approx(bound / 2.0, rel=0.05)
    assert _model_free_errors(model, r.suggestion, n, 50)[-1] < below[0]


def test_the_default_model_free_step_is_refused_on_the_users_plant() -> None:
    [r] = check_settings('model_free', ModelFreeSettings(), DT, 100, USER)
    bound, _ = model_free_step_bound(USER.model, 100)
    assert bound < ModelFreeSettings.step_size
    assert r.value == ModelFreeSettings.step_size and r.suggestion < bound


def test_learning_from_the_feedback_signal_without_feedback_is_refused() -> None:
    [r] = check_settings('pd_type', ILCSettings(), DT, 100, USER)
    assert r.line().startswith("ilc_learner.learning_signal = feedback must be 'error' when "
                               'the loop has no feedback controller')
    assert r.line().endswith('(try error)')
    for known in (True, None):   # a PD closes the loop, or nothing is known
        plant = PlantKnowledge(USER.model, has_feedback=known)
        assert check_settings('pd_type', ILCSettings(), DT, 100, plant) == []


def test_a_lead_beyond_the_trial_and_a_zero_learning_operator_are_refused() -> None:
    [lead] = check_settings('pd_type', ILCSettings(lead_samples=100, learning_signal='error'),
                            DT, 100, USER)
    assert lead.line() == ('ilc_learner.lead_samples = 100 samples must be below the trial '
                           'length N = 100 samples (try 2 samples)')
    assert check_settings('pd_type', ILCSettings(lead_samples=99, learning_signal='error'),
                          DT, 100, USER) == []
    [zero] = check_settings('pd_type', ILCSettings(kp=0.0, kd_s=0.0, learning_signal='error'),
                            DT, 100, USER)
    assert zero.setting == 'ilc_learner.kp' and zero.suggestion == ILCSettings.kp


def test_an_excitation_at_the_current_limit_is_refused() -> None:
    plant = PlantKnowledge(first_order(), True)
    [r] = check_settings('model_free', ModelFreeSettings(step_size=0.1, excitation_a=10.0),
                         DT, 100, plant, current_limit_a=10.0)
    assert r.line() == ('ilc_learner.model_free_excitation_a = 10 A must be below the current '
                        f'limit 10 A (try {ModelFreeSettings.excitation_a:g} A)')
    assert check_settings('model_free', ModelFreeSettings(step_size=0.1, excitation_a=10.0),
                          DT, 100, plant) == []   # no limit


def test_derived_defaults_follow_from_the_model() -> None:
    bound, _ = model_free_step_bound(USER.model, 100)
    [step] = derived_defaults('model_free', DT, 100, USER)
    assert step.param == 'model_free_step_size'
    assert step.value == pytest.approx(bound / 2.0, rel=0.05) and 'half' in step.reason
    found = {d.param: d.value for d in derived_defaults('pd_type', DT, 100, USER)}
    # one sample of delay + one of the plant: the impulse response moves at sample 2
    assert relative_degree(USER.model) == 2 == found['lead_samples']
    assert 0.0 < found['q_cutoff_hz'] < 50.0
    assert {d.param for d in derived_defaults('inverse', DT, 100, USER)} == {
        'inverse_q_cutoff_hz'}
    assert derived_defaults('model_free', DT, 100, PlantKnowledge()) == []   # no model
