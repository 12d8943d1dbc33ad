"""Convergence analysis: lifted matrices by hand, learning circles against direct
transfer-function evaluation, the default design's verdicts (λ = 0 flagged, λ = 1
passes), Q-filter, predicted converged error, and the analyze_convergence command.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_controller.convergence import analyze_convergence
from ilc_controller.learning_circles import (continuous_learning_map, q_filter_gain,
                                             sampled_learning_map)
from ilc_controller.lifted_iteration import (lifted_iteration_matrix, lifted_learning_operator,
                                             lifted_q_filter)
from ilc_controller.linear_trial import linear_trial, predict_converged_error
from ilc_model.lifted import impulse_responses, lifted_toeplitz
from ilc_model.pd_loop import markov_parameters, sampled_closed_loop
from ilc_controller.ilc import ILCSettings, pd_type_update, q_filter
from ilc_controller.pd import PDController
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from trajectory_server.profiles import printer_profile, sinusoid_profile

DT = 1e-3
KP, KD = 207.8, 4.10
M, KM, D = 0.3, 5.7, 3.0
ROOT = Path(__file__).resolve().parents[4]


def _first_order(alpha: float = 20.0, beta: float = 50.0) -> LinearFrictionPlant:
    """dx/dt = −α x + β i, y = x, no velocity measurement (c_v = 0)."""
    return LinearFrictionPlant(a=[[-alpha]], b_i=[beta], b_f=[1.0], c_v=[0.0], c_y=[1.0],
                               coulomb_friction_n=0.0, coulomb_slope_s_per_m=1.0,
                               motor_constant_n_per_a=1.0, name='first-order')


# ------------------------------------------------------------ impulse responses
@pytest.mark.parametrize('n', [0, 1, 2, 3, 4, 5, 10, 17, 101, 10_000])
def test_impulse_responses_in_blocks_equal_the_sample_by_sample_recursion(n: int) -> None:
    """The blocked Markov parameters equal x ← a x one sample at a time (the default
    plant's PD loop, state, current and disturbance inputs, two output rows) to 1e-12 of
    their peak, and h_0 = 0; block edges (n = m² + 1, m² ± 1) included.
    """
    loop = sampled_closed_loop(LinearFrictionPlant.rigid(), DT, KP, KD)
    rows = np.vstack([loop.c_y, loop.k])
    inputs = np.column_stack([loop.gamma_i, loop.gamma_d])
    expected = np.zeros((2, 2, n))
    x = inputs.copy()
    for i in range(1, n):
        expected[:, :, i] = rows @ x
        x = loop.a_cl @ x
    h = impulse_responses(loop.a_cl, rows, inputs, n)
    assert h.shape == (2, 2, n)
    if n:
        scale = np.max(np.abs(expected), axis=2, keepdims=True) + 1e-300
        assert np.max(np.abs(h - expected) / scale) < 1e-12
        assert not h[..., 0].any()
    np.testing.assert_allclose(markov_parameters(loop, n, loop.c_y), expected[0, 0],
                               rtol=0, atol=1e-12 * (np.max(np.abs(expected[0, 0])) if n else 0))


# ------------------------------------------------------------ lifted, by hand
def test_lifted_matrices_by_hand_first_order_n4_error_learning():
    alpha, beta, kp_pd, dt = 20.0, 50.0, 3.0, 0.01
    phi = math.exp(-alpha * dt)
    gam = beta * (1.0 - phi) / alpha
    acl = phi - gam * kp_pd
    h1, h2, h3 = gam, acl * gam, acl ** 2 * gam
    loop = sampled_closed_loop(_first_order(alpha, beta), dt, kp_pd, 0.0)
    assert loop.a_cl[0, 0] == pytest.approx(acl, rel=1e-12)
    h = markov_parameters(loop, 4, loop.c_y)
    np.testing.assert_allclose(h, [0.0, h1, h2, h3], rtol=1e-12)
    kp = 0.5
    st = ILCSettings(kp=kp, kd_s=0.0, lead_samples=1, learning_signal='error')
    p = lifted_toeplitz(h)
    np.testing.assert_allclose(p, [[0, 0, 0, 0], [h1, 0, 0, 0], [h2, h1, 0, 0], [h3, h2, h1, 0]],
                               rtol=1e-12)
    # L s = kp·s[n+1], the last sample held
    l_op = lifted_learning_operator(4, dt, st)
    np.testing.assert_array_equal(l_op, kp * np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1],
                                                       [0, 0, 0, 1]]))
    m = lifted_iteration_matrix(p, l_op, lifted_q_filter(4, dt, st))
    by_hand = np.array([[1 - kp * h1, 0, 0, 0],
                        [-kp * h2, 1 - kp * h1, 0, 0],
                        [-kp * h3, -kp * h2, 1 - kp * h1, 0],
                        [-kp * h3, -kp * h2, -kp * h1, 1]])
    np.testing.assert_allclose(m, by_hand, rtol=1e-12, atol=1e-15)
    rep = analyze_convergence(_first_order(alpha, beta), dt, kp_pd, 0.0, st, n_lift=4,
                              predict=False)
    assert rep.relative_degree == 1
    assert rep.rho == pytest.approx(abs(1 - kp * h1), rel=1e-9)   # last sample left out
    assert rep.rho_full == pytest.approx(1.0, abs=1e-12)          # the dead last input
    assert rep.sigma_max == pytest.approx(np.linalg.norm(by_hand[:3, :3], 2), rel=1e-9)


def test_lifted_matrices_by_hand_n3_pd_type_feedback_learning():
    alpha, beta, kp_pd, dt = 5.0, 40.0, 2.0, 0.02
    loop = sampled_closed_loop(_first_order(alpha, beta), dt, kp_pd, 0.0)
    h = markov_parameters(loop, 3, loop.k)  # learning from u_fb = Kp·(r − y): row K = Kp
    phi = math.exp(-alpha * dt)
    gam = beta * (1.0 - phi) / alpha
    h1, h2 = kp_pd * gam, kp_pd * (phi - gam * kp_pd) * gam
    np.testing.assert_allclose(h, [0.0, h1, h2], rtol=1e-12)
    kp, kd = 0.7, 0.01
    c = kd / dt
    st = ILCSettings(kp=kp, kd_s=kd, lead_samples=1)
    l_op = lifted_learning_operator(3, dt, st)
    # (L s)[n] = kp s[n+1] + c (s[n+1] − s[n]); the last row: s[3] held at s[2]
    np.testing.assert_allclose(l_op, [[-c, kp + c, 0], [0, -c, kp + c], [0, 0, kp]], rtol=1e-14)
    m = lifted_iteration_matrix(lifted_toeplitz(h), l_op, np.eye(3))
    by_hand = np.array([[1 - (kp + c) * h1, 0, 0],
                        [-((kp + c) * h2 - c * h1), 1 - (kp + c) * h1, 0],
                        [-kp * h2, -kp * h1, 1]])
    np.testing.assert_allclose(m, by_hand, rtol=1e-12, atol=1e-15)


def test_lifted_q_filter_is_the_implementation_and_has_norm_at_most_one():
    st = ILCSettings(q_cutoff_hz=100.0)
    q = lifted_q_filter(120, DT, st)
    x = np.random.default_rng(1).standard_normal(120)
    np.testing.assert_allclose(q @ x, q_filter(x, DT, 100.0, 2), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(q, q.T, atol=1e-12)
    assert np.linalg.norm(q, 2) <= 1.0 + 1e-12
    np.testing.assert_array_equal(lifted_q_filter(5, DT, ILCSettings()), np.eye(5))


@pytest.mark.parametrize('signal, kp, kd', [('feedback', 1.0, 0.0128), ('error', 200.0, 1.0)])
def test_lifted_iteration_equals_the_on_line_update(signal, kp, kd):
    """Δu_{k+1} = M Δu_k + Q L d with d the learning signal at Δu = 0 is exactly what
    pd_type_update does on the (linear) closed loop.
    """
    plant = LinearFrictionPlant.rigid()
    ref = sinusoid_profile(DT, 0.15, 0.01, 5.0, fade_in_s=0.0)
    st = ILCSettings(kp=kp, kd_s=kd, lead_samples=1, learning_signal=signal, q_cutoff_hz=100.0)
    key = 'u_fb' if signal == 'feedback' else 'e'
    n = ref.n
    loop = sampled_closed_loop(plant, DT, KP, KD)
    row = loop.k if signal == 'feedback' else loop.c_y
    p = lifted_toeplitz(markov_parameters(loop, n, row))
    l_op = lifted_learning_operator(n, DT, st)
    q = lifted_q_filter(n, DT, st)
    m = lifted_iteration_matrix(p, l_op, q)
    d = linear_trial(plant, ref, KP, KD)[key]
    du = np.random.default_rng(2).standard_normal(n) * 0.1
    s = linear_trial(plant, ref, KP, KD, du)[key]
    np.testing.assert_allclose(s, d - p @ du, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pd_type_update(du, s, DT, st), m @ du + q @ (l_op @ d),
                               rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_linear_trial_matches_the_simulator_on_a_linear_plant(model):
    params = RigidParams(coulomb_friction_n=0.0)
    plant = (LinearFrictionPlant.rigid(params) if model == 'rigid'
             else LinearFrictionPlant.flexible(params))
    ref = printer_profile(dt=DT, duration_s=1.5, dwell_s=0.1)
    dist = Disturbance(2.0, 0.9)
    du = 0.05 * np.sin(np.arange(ref.n) * 0.01)
    sim = SliderSimulation(plant, DT, disturbance=dist)
    ref_sim = simulate_closed_loop(sim, ref, PDController(KP, KD), du)
    lin = linear_trial(plant, ref, KP, KD, du, disturbance=dist)
    np.testing.assert_allclose(lin['y'], ref_sim['y'], rtol=0, atol=1e-10)
    np.testing.assert_allclose(lin['u_fb'], ref_sim['u_fb'], rtol=0, atol=1e-8)


# ------------------------------------------------------------ learning circle
def _rigid_tf(s):
    g = KM / (M * s ** 2 + D * s)
    f = KP + KD * s
    return g, f


@pytest.mark.parametrize('signal', ['feedback', 'error'])
def test_continuous_map_against_the_transfer_functions(signal):
    freqs = np.array([0.3, 3.0, 10.0, 40.0, 400.0])
    st = ILCSettings(kp=1.0, kd_s=0.0128, learning_signal=signal)
    s = 2j * np.pi * freqs
    g, f = _rigid_tf(s)
    pc = f * g / (1 + f * g) if signal == 'feedback' else g / (1 + f * g)  # eq. 18 / G/(1+FG)
    expected = pc * (1.0 + 0.0128 * s)
    got = continuous_learning_map(LinearFrictionPlant.rigid(), KP, KD, st, freqs)
    np.testing.assert_allclose(got, expected, rtol=1e-9)


@pytest.mark.parametrize('lead', [0, 1, 2])
def test_sampled_map_against_the_zoh_transfer_functions(lead):
    """P(z) = T/(1 + T), T = Kp·Gy + Kd·Gv from scipy's ZOH of the rigid plant (y and
    the measured velocity v), L(z) = z^λ (kp + kd (1 − z⁻¹)/dt).
    """
    a = np.array([[-D / M, 0.0], [1.0, 0.0]])
    b = np.array([[KM / M], [0.0]])
    c = np.array([[0.0, 1.0], [1.0, 0.0]])
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, np.zeros((2, 1))), DT, method='zoh')
    freqs = np.array([1.0, 10.0, 123.0, 499.0, 500.0])
    z = np.exp(2j * np.pi * freqs * DT)

    def tf(row):
        num, den = scipy.signal.ss2tf(ad, bd, cd[row:row + 1], dd[row:row + 1])
        return np.polyval(num[0], z) / np.polyval(den, z)

    t = KP * tf(0) + KD * tf(1)
    lz = z ** lead * (1.0 + 0.0128 * (1 - 1 / z) / DT)
    expected = lz * t / (1 + t)
    st = ILCSettings(lead_samples=lead)
    got = sampled_learning_map(LinearFrictionPlant.rigid(), DT, KP, KD, st, freqs)
    np.testing.assert_allclose(got, expected, rtol=1e-7)


def test_q_filter_gain_against_scipy():
    st = ILCSettings(q_cutoff_hz=100.0, q_order=2)
    freqs = np.array([0.0, 50.0, 100.0, 300.0, 500.0])
    sos = scipy.signal.butter(2, 100.0, fs=1000.0, output='sos')
    _, hq = scipy.signal.sosfreqz(sos, worN=freqs, fs=1000.0)
    np.testing.assert_allclose(q_filter_gain(st, freqs, DT), np.abs(hq) ** 2, rtol=1e-9, atol=1e-15)
    assert q_filter_gain(st, [100.0], DT)[0] == pytest.approx(0.5, rel=1e-9)  # -3 dB per pass
    assert q_filter_gain(st, [100.0])[0] == pytest.approx(0.5)                 # analog
    np.testing.assert_array_equal(q_filter_gain(ILCSettings(), freqs, DT), np.ones(5))


# ------------------------------------------------------- the default design
@pytest.fixture(scope='module')
def reports():
    ref = printer_profile(dt=DT)
    dist = Disturbance(2.0, 8.0)
    out = {}
    for model in ('rigid', 'flexible'):
        plant = getattr(LinearFrictionPlant, model)()
        for name, st in (('lead0', ILCSettings(lead_samples=0)), ('lead1', ILCSettings()),
                         ('lead1_q100', ILCSettings(q_cutoff_hz=100.0)),
                         ('lead0_q100', ILCSettings(lead_samples=0, q_cutoff_hz=100.0))):
            out[model, name] = analyze_convergence(plant, DT, KP, KD, st, n_lift=200, reference=ref,
                                                   disturbance=dist, max_iterations=120)
    return out


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_without_lead_the_design_is_flagged(reports, model):
    """λ = 0: ρ = 1 (L P has no diagonal) and the sampled circle fails at Nyquist
    (2.08 rigid): converges for a few iterations, then diverges.
    """
    r = reports[model, 'lead0']
    assert r.circle_continuous < 1.0                     # the paper's eq. 23 is met ...
    assert r.circle_sampled > 2.0                        # ... the sampled circle is not
    assert r.circle_sampled_hz == pytest.approx(500.0)
    assert r.circle_sampled_nyquist == pytest.approx(r.circle_sampled)
    if model == 'rigid':
        assert r.circle_sampled == pytest.approx(2.078, abs=2e-3)
    assert r.rho == pytest.approx(1.0, abs=1e-9)
    assert r.verdict == 'divergent' and r.transient_growth and r.flagged
    p = r.predicted
    assert not p.converged
    assert p.best_iteration <= 10 and p.best_max_abs_error_m < 5e-5
    assert p.max_abs_error_m > 100 * p.best_max_abs_error_m


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_one_sample_lead_passes(reports, model):
    r = reports[model, 'lead1']
    assert r.verdict == 'monotonic' and not r.flagged
    assert r.circle_sampled < 1.0 and r.sigma_max < 1.0
    if model == 'rigid':
        assert r.circle_sampled == pytest.approx(0.52, abs=0.01)
        assert 9.0 < r.circle_sampled_hz < 12.0
        # ρ is set by the diagonal 1 − (kp + kd/dt)·h_1
        loop = sampled_closed_loop(LinearFrictionPlant.rigid(), DT, KP, KD)
        h1 = float(loop.k @ loop.gamma_i)
        assert r.rho == pytest.approx(abs(1 - (1.0 + 0.0128 / DT) * h1), rel=1e-6)
        assert r.sigma_max <= r.circle_sampled + 1e-9  # finite Toeplitz: σ ≤ H∞ norm
    assert r.predicted.converged
    assert r.predicted.max_abs_error_m < 1e-6           # 6.2e-7 m rigid, 9.2e-7 m flexible


@pytest.mark.parametrize('model', ['rigid', 'flexible'])
def test_q_filter_keeps_the_circle_below_one_at_high_frequency(reports, model):
    for name in ('lead1_q100', 'lead0_q100'):
        r = reports[model, name]
        assert r.circle_sampled <= 1.0 and not r.flagged
        assert r.verdict == 'monotonic'
        high = r.freqs_sampled_hz > 250.0
        assert np.max(r.sampled_curve[high]) < 0.1
        assert r.circle_sampled_nyquist < 1e-6
        assert r.predicted.converged
    # the price of the Q-filter: a floor
    assert reports[model, 'lead1_q100'].predicted.max_abs_error_m > \
        2 * reports[model, 'lead1'].predicted.max_abs_error_m
    # without the Q-filter's help at Nyquist, λ = 0 is still flagged
    assert reports[model, 'lead0'].flagged


def test_circle_value_is_the_max_of_the_direct_evaluation(reports):
    r = reports['rigid', 'lead1']
    f = np.array([1.0, 5.0, 10.0, r.circle_sampled_hz, 100.0, 500.0])
    direct = np.abs(1 - sampled_learning_map(LinearFrictionPlant.rigid(), DT, KP, KD,
                                             ILCSettings(), f))
    assert np.all(direct <= r.circle_sampled + 1e-12)
    assert direct[3] == pytest.approx(r.circle_sampled, rel=1e-12)


def test_asymptotic_only_with_transient_growth_is_flagged():
    """Kp = 2: ρ < 1 on the horizon (the diagonal) but σ > 1 and the sampled circle
    1.6 > 1: flagged although not 'divergent'.
    """
    r = analyze_convergence(LinearFrictionPlant.rigid(), DT, KP, KD, ILCSettings(kp=2.0),
                            n_lift=150)
    assert r.verdict == 'asymptotic only'
    assert r.rho < 1.0 <= r.sigma_max
    assert r.transient_growth and r.flagged
    assert r.predicted is None and math.isnan(r.lifted_max_abs_error_m)


def test_lifted_fixed_point_equals_the_iterated_limit_on_a_short_trial():
    ref = sinusoid_profile(DT, 0.2, 0.01, 5.0, fade_in_s=0.0)
    st = ILCSettings(q_cutoff_hz=100.0)
    plant = LinearFrictionPlant.rigid()
    r = analyze_convergence(plant, DT, KP, KD, st, n_lift=ref.n, reference=ref)
    assert r.lifted_start_s == 0.0
    assert r.predicted.converged
    assert r.lifted_max_abs_error_m == pytest.approx(r.predicted.max_abs_error_m, rel=1e-5)


def test_leading_rest_is_skipped_for_the_lifted_window():
    ref = printer_profile(dt=DT, duration_s=2.0)  # at rest for the first 0.5 s
    r = analyze_convergence(LinearFrictionPlant.rigid(), DT, KP, KD, ILCSettings(), n_lift=300,
                            reference=ref, predict=False)
    assert r.lifted_start_s == pytest.approx(0.501 - 0.010)  # r leaves rest at sample 501
    assert 0.0 < r.lifted_max_abs_error_m < 1e-5
    assert r.predicted is None


def test_settings_errors():
    with pytest.raises(ValueError, match='n_lift'):
        analyze_convergence(LinearFrictionPlant.rigid(), DT, KP, KD, ILCSettings(), n_lift=2)
    with pytest.raises(ValueError, match='q_cutoff_hz'):
        analyze_convergence(LinearFrictionPlant.rigid(), DT, KP, KD, ILCSettings(q_cutoff_hz=600.0))
    with pytest.raises(ValueError, match='pd_kp'):
        sampled_closed_loop(LinearFrictionPlant.rigid(), DT, -1.0, KD)


def test_predict_stops_on_divergence_quickly():
    ref = printer_profile(dt=DT, duration_s=3.0)
    p = predict_converged_error(LinearFrictionPlant.rigid(), ref, KP, KD,
                                ILCSettings(lead_samples=0), max_iterations=200)
    assert not p.converged and p.iterations < 60
    assert len(p.history_m) == p.iterations + 1


# ------------------------------------------------------------ the command
@pytest.fixture(scope='module')
def command(load_script):
    return load_script('analyze_convergence')


@pytest.fixture
def empty_config(tmp_path):
    path = tmp_path / 'empty.yaml'
    path.write_text('{}\n')
    return path


def test_command_writes_the_plot_and_exits_0(command, tmp_path, empty_config, capsys):
    png = tmp_path / 'plots' / 'circle.png'
    rc = command.main(['--config', str(empty_config), '--n-lift', '120', '--plot', str(png)])
    out = capsys.readouterr().out
    assert rc == 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000
    for text in ('learning circle, continuous', 'learning circle, sampled', 'rho =', 'sigma_max =',
                 'verdict: monotonic', 'predicted converged max|e|', 'design OK'):
        assert text in out


def test_command_flags_no_lead_with_exit_2(command, tmp_path, empty_config, capsys):
    rc = command.main(['--config', str(empty_config), '--lead', '0', '--n-lift', '120',
                       '--no-predict', '--plot', str(tmp_path / 'l0.png')])
    captured = capsys.readouterr()
    assert rc == 2
    assert 'verdict: divergent' in captured.out and 'FLAGGED' in captured.err
    assert (tmp_path / 'l0.png').is_file()


def test_command_reads_config_overrides(command, tmp_path, capsys):
    cfg = tmp_path / 'exp.yaml'
    cfg.write_text('slider_sim:\n  model: flexible\n  noise_std_m: 0.0\n'
                   'ilc_learner:\n  ros__parameters:\n    lead_samples: 0\n    storage_dir: /x\n'
                   'pd_controller:\n  kp_a_per_m: 207.8\n')
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict']) == 2
    assert 'flexible' in capsys.readouterr().out
    # command-line flags win over the file
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict',
                         '--lead', '1']) == 0
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict', '--lead', '0',
                         '--q-cutoff', '100']) == 0


def test_command_errors_exit_1(command, tmp_path, capsys):
    assert command.main(['--config', str(tmp_path / 'missing.yaml')]) == 1
    bad = tmp_path / 'bad.yaml'
    bad.write_text('pd_controller:\n  kp_a_per_m: fast\n')
    assert command.main(['--config', str(bad)]) == 1
    assert 'kp_a_per_m' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        command.main(['--signal', 'nonsense'])
    assert exc.value.code == 1


def test_command_refuses_a_misspelt_parameter(command, tmp_path, capsys):
    """A typo would otherwise be analysed silently as the default (issue 7)."""
    cfg = tmp_path / 'typo.yaml'
    cfg.write_text('ilc_learner:\n  lead_sample: 0\n')
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict']) == 1
    err = capsys.readouterr().err
    assert 'ilc_learner.lead_sample' in err and 'did you mean lead_samples' in err
    cfg.write_text('nodes:\n  slider_sim:\n    mass_kgg: 0.4\n')     # a run's params.yaml
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict']) == 1
    assert 'slider_sim.mass_kgg' in capsys.readouterr().err
    cfg.write_text('ilc_learner:\n  use_sim_time: false\n  storage_dir: /x\n  law: pd_type\n')
    assert command.main(['--config', str(cfg), '--n-lift', '100', '--no-predict']) == 0


@pytest.mark.parametrize('law', ['norm_optimal', 'gradient', 'inverse', 'mimo_norm_optimal',
                                 'mimo_gradient', 'constrained', 'mimo_inverse'])
def test_command_analyses_the_other_laws(command, tmp_path, capsys, law):
    """The orchestrator's design check must not refuse the new laws: exit 0 and
    'design OK' for the defaults, with the prediction on the numpy closed loop.
    """
    cfg = tmp_path / 'law.yaml'
    cfg.write_text(f'ilc_learner:\n  law: {law}\n')
    png = tmp_path / 'law.png'
    rc = command.main(['--config', str(cfg), '--n-lift', '60', '--law-iterations', '2',
                       '--plot', str(png)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f'learning law {law}' in out and 'true model' in out and 'design OK' in out
    assert 'predicted max|e| on the numpy closed loop' in out and png.is_file()


def test_command_law_with_a_true_model_file_that_breaks_it(command, tmp_path, capsys):
    """Design: the Table-1 loop; "true": a loop with 20x the gain. The gradient step
    chosen for the design is then far too large: flagged with exit 2.
    """
    from ilc_model.pd_loop import closed_loop_lti
    from ilc_model.slider import LinearFrictionPlant
    import yaml
    m = closed_loop_lti(LinearFrictionPlant.rigid(), 1e-3, 207.8, 4.10)
    true = {'plant': {'a': m.a.tolist(), 'b': (20 * m.b[:, None]).tolist(),
                      'c': [m.c.tolist()], 'd': [[0.0]], 'dt': 1e-3}}
    path = tmp_path / 'true.yaml'
    path.write_text(yaml.safe_dump(true))
    empty = tmp_path / 'empty.yaml'
    empty.write_text('{}\n')
    rc = command.main(['--config', str(empty), '--law', 'gradient', '--true-model-file', str(path),
                       '--n-lift', '80', '--no-predict'])
    captured = capsys.readouterr()
    assert rc == 2, captured.out
    assert 'true model (model file' in captured.out and 'divergent' in captured.out
    assert 'FLAGGED' in captured.err


def test_the_default_design_check_does_not_import_scipy_signal():
    """The orchestrator's design check runs beside every start of the nodes: importing
    scipy.signal costs ~2 s of CPU there, so the default design (no Q-filter) must not.
    """
    import subprocess
    import sys
    code = ('import sys\n'
            'from ilc_motion.design_analysis import analyze\n'
            'from ilc_motion.design_parser import build_parser\n'
            'r = analyze(build_parser().parse_args([]))\n'
            'print(r.verdict)\n'
            'print("scipy.signal" in sys.modules)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split('\n')
    assert out[0].startswith('design OK'), out
    assert out[1] == 'False', out


@pytest.mark.parametrize('law', ['mimo_norm_optimal', 'mimo_inverse'])
def test_command_judges_a_mimo_law_on_the_coupled_model(command, capsys, law):
    """gantry_coupled.yaml: beside each joint's loop, the MIMO law over both joints on
    their coupled model (the 7 % coupling), which is what runs.
    """
    cfg = ROOT / 'scripts' / 'config' / 'gantry_coupled.yaml'
    rc = command.main(['--config', str(cfg), '--law', law, '--n-lift', '40', '--no-predict'])
    out = capsys.readouterr().out
    assert rc == 0, out
    [line] = [x for x in out.splitlines() if x.startswith('coupled model')]
    assert '[0.0, 0.07, 0.07, 0.0]' in line and "['gantry_x', 'gantry_y'] at once" in line
    assert 'coupled: monotonic)' in out.splitlines()[-1]
    if law == 'mimo_inverse':     # γ = 0.5 (the Q-filter's edges aside)
        assert float(line.split('rho = ')[1].split(',')[0]) == pytest.approx(0.5, abs=1e-3)


def test_command_predicts_the_saturated_move_as_it_runs(command, capsys):
    """saturated_move.yaml with the constrained law: the design model is the loop with
    the PD's reply (the limit on the total current, as the live learner's), and the
    predicted trials run on the drive's 3 A limit: the experiment CLI's figures
    (docs/LAWS_MIMO_CONSTRAINED.md, Table 2) to 4 digits.
    """
    cfg = ROOT / 'scripts' / 'config' / 'saturated_move.yaml'
    rc = command.main(['--config', str(cfg), '--n-lift', '40', '--law-iterations', '3'])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert 'the 3 A limit makes the constrained update non-linear' in out
    [line] = [x for x in out.splitlines() if x.startswith('predicted max|e|')]
    peaks = [float(x) for x in line.split(': ')[1].removesuffix(' m').split(', ')]
    np.testing.assert_allclose(peaks, [1.774e-02, 3.751e-03, 1.338e-03, 1.063e-03], rtol=5e-4)
