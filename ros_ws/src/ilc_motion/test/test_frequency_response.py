"""The closed loop's frequency response measured from two trials (δu = u_ff,k+1 −
u_ff,k, δe = e_k+1 − e_k = −P δu) against the model's, on the numpy closed loop of a
linear rigid slider (no Coulomb friction, 2 N repeating step disturbance, 1e-7 m
position noise): with a multisine excitation trial the estimate is within 5 % of the
model where the coherence is >= 0.9 (1-50 Hz, the excited band; measured 3.3 %), with
two ILC trials within 20 % where it is >= 0.99; where nothing was excited the
coherence is low.
"""
from __future__ import annotations

import numpy as np
import pytest

from ilc_controller.closed_loop import simulate_closed_loop
from ilc_model.frequency_response import (COHERENCE_THRESHOLD, FrequencyResponse,
                                          estimate_from_trials, load_frequency_response)
from ilc_controller.ilc import ILCSettings
from ilc_controller.laws.pd_type import PDTypeLaw
from ilc_model.pd_loop import closed_loop_lti
from ilc_controller.pd import PDController
from ilc_model.disturbance import Disturbance
from ilc_model.slider import LinearFrictionPlant, RigidParams
from ilc_model.simulation import SliderSimulation
from trajectory_server.profiles import make_reference

DT = 1e-3
KP, KD = 207.8, 4.10
TOL = 0.05          # relative error of the estimate where the coherence is >= 0.9


@pytest.fixture(scope='module')
def loop():
    plant = LinearFrictionPlant.rigid(RigidParams(coulomb_friction_n=0.0))
    sim = SliderSimulation(plant, DT, disturbance=Disturbance(2.0, 8.0), noise_std_m=1e-7)
    ref = make_reference('printer', duration_s=10.0, stroke_m=0.1, move_time_s=0.2,
                         dwell_s=0.5, start_m=0.0, dt=DT)
    return sim, ref, PDController(KP, KD), closed_loop_lti(plant, DT, KP, KD)


def _multisine(n, freqs_hz, peak_a, seed=0):
    t = np.arange(n) * DT
    rng = np.random.default_rng(seed)
    x = sum(np.cos(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in freqs_hz)
    return peak_a * x / np.max(np.abs(x))


def _relative_error(frf, model):
    p = model.frequency_response(frf.freqs_hz)
    return np.abs(frf.response - p) / np.abs(p)


def test_multisine_excitation_trial_matches_the_model_where_coherent(loop, tmp_path):
    sim, ref, pd, model = loop
    du = _multisine(ref.n, np.arange(1, 101) * 0.5, 0.05)          # 0.5 .. 50 Hz
    base = simulate_closed_loop(sim, ref, pd, np.zeros(ref.n), trial=1)
    excited = simulate_closed_loop(sim, ref, pd, du, trial=2)
    frf = estimate_from_trials(base, excited, DT, segment_samples=2000)
    f, coh = frf.freqs_hz, frf.coherence
    band = (f >= 1.0) & (f <= 50.0)
    assert np.all(coh[band] >= COHERENCE_THRESHOLD)
    assert np.max(_relative_error(frf, model)[band]) < TOL
    quiet = f >= 100.0                                       # nothing excited there
    assert np.median(coh[quiet]) < 0.3 and np.mean(frf.reliable()[quiet]) < 0.05
    # the PD-output map (learning from u_fb): δu_fb = −(K x) response = −P_s δu
    z = np.exp(2j * np.pi * f[band] * DT)
    from ilc_model.pd_loop import sampled_closed_loop
    from ilc_model.slider import LinearFrictionPlant as LFP
    cl = sampled_closed_loop(LFP.rigid(RigidParams(coulomb_friction_n=0.0)), DT, KP, KD)
    p_s = np.array([cl.k @ np.linalg.solve(zi * np.eye(2) - cl.a_cl, cl.gamma_i) for zi in z])
    assert np.max(np.abs(frf.feedback_response(f[band]) - p_s) / np.abs(p_s)) < TOL
    # the file round trip
    back = load_frequency_response(frf.save(tmp_path / 'frf.npz'))
    np.testing.assert_array_equal(back.response, frf.response)
    np.testing.assert_array_equal(back.coherence, frf.coherence)
    assert back.dt == DT and back.segments == frf.segments == 9


def test_two_ilc_trials_measure_the_loop_where_the_update_excites_it(loop):
    """An ILC update's δu comes in bursts (at the moves): Welch's segments leak, so the
    estimate is looser than with a stationary excitation: within 20 % where γ² >= 0.99
    (measured: 15 %; 22 % where γ² >= 0.9).
    """
    sim, ref, pd, model = loop
    law = PDTypeLaw(ILCSettings(), DT)
    trial0 = simulate_closed_loop(sim, ref, pd, np.zeros(ref.n), trial=0)
    du1 = law.update(np.zeros(ref.n), trial0)
    trial1 = simulate_closed_loop(sim, ref, pd, du1, trial=1)
    du2 = law.update(du1, trial1)
    trial2 = simulate_closed_loop(sim, ref, pd, du2, trial=2)
    frf = estimate_from_trials(trial1, trial2, DT)            # default: N/8 per segment
    good = frf.reliable(0.99)
    assert good.sum() >= 20, f'only {good.sum()} coherent frequencies'
    assert np.max(_relative_error(frf, model)[good]) < 0.2
    assert np.median(frf.coherence[frf.freqs_hz >= 200.0]) < 0.5


def test_bad_input_is_refused(loop, tmp_path):
    sim, ref, pd, _ = loop
    a = simulate_closed_loop(sim, ref, pd, np.zeros(ref.n), trial=1)
    with pytest.raises(ValueError, match='nothing was excited'):
        estimate_from_trials(a, a, DT)
    other = dict(a, r=a['r'] + 1e-3)
    with pytest.raises(ValueError, match='different references'):
        estimate_from_trials(a, other, DT)
    with pytest.raises(ValueError, match="no 'u_ff' signal"):
        estimate_from_trials({'r': a['r'], 'e': a['e']}, a, DT)
    with pytest.raises(ValueError, match='segment_samples'):
        estimate_from_trials(a, dict(a, u_ff=a['u_ff'] + 1e-3), DT, segment_samples=4)
    np.save(tmp_path / 'x.npy', np.zeros(3))
    np.savez(tmp_path / 'other.npz', a=np.zeros(3))
    with pytest.raises(ValueError, match='not a frequency response'):
        load_frequency_response(tmp_path / 'other.npz')
    with pytest.raises(ValueError, match='coherence must lie'):
        FrequencyResponse(np.array([0.0, 1.0]), np.ones(2), np.array([0.5, 2.0]), DT)


# ------------------------------------------------- as a model file, in the analysis
@pytest.fixture(scope='module')
def measured(loop, tmp_path_factory):
    """A multisine excitation measured on the linear loop, saved as FRF.npz."""
    sim, ref, pd, _ = loop
    du = _multisine(ref.n, np.arange(1, 101) * 0.5, 0.05)
    base = simulate_closed_loop(sim, ref, pd, np.zeros(ref.n), trial=1)
    excited = simulate_closed_loop(sim, ref, pd, du, trial=2)
    frf = estimate_from_trials(base, excited, DT, segment_samples=2000)
    return frf.save(tmp_path_factory.mktemp('frf') / 'frf.npz')


def test_the_laws_refuse_a_measured_response(measured):
    from ilc_controller.laws import model_from_file
    from ilc_model.model_file import ModelFileError, load_analysis_model, load_design_model
    for load in (lambda: load_design_model(measured, DT),
                 lambda: model_from_file('norm_optimal', measured, DT)):
        with pytest.raises(ModelFileError, match='measured frequency response: it has no '
                                                 r'state space \(A, B, C, D\)'):
            load()
    assert isinstance(load_analysis_model(measured, DT), FrequencyResponse)
    with pytest.raises(ModelFileError, match='measured at dt = 0.001 s'):
        load_analysis_model(measured, 2e-3)


def test_the_analysis_checks_the_learning_circle_on_the_measured_response(
        measured, load_script, tmp_path, capsys):
    command = load_script('analyze_convergence')
    empty = tmp_path / 'empty.yaml'
    empty.write_text('{}\n')
    base = ['--config', str(empty), '--n-lift', '60', '--no-predict']
    # pd_type (learning from the PD output): inside the circle where coherent
    assert command.main(base + ['--true-model-file', str(measured)]) == 0
    out = capsys.readouterr().out
    assert 'learning circle on the measured response' in out and 'coherence >= 0.9' in out
    value = float(out.split('learning circle on the measured response')[1].split('max = ')[1]
                  .split()[0])
    assert 0.0 < value < 1.0
    # the same measurement with 3x the gain of the PD-output map: outside, flagged
    frf = load_frequency_response(measured)
    tripled = FrequencyResponse(frf.freqs_hz, frf.response, frf.coherence, DT, frf.segments,
                                3.0 * frf.response_feedback).save(tmp_path / 'x3.npz')
    assert command.main(base + ['--true-model-file', str(tripled)]) == 2
    captured = capsys.readouterr()
    assert 'FLAGGED design (measured learning circle > 1)' in captured.err
    # a model-based law: its stationary learning circle on the measured response
    assert command.main(base + ['--law', 'gradient', '--true-model-file', str(measured)]) == 0
    out = capsys.readouterr().out
    assert 'learning circle on the measured response' in out
    # ... and as the law's design model: refused, exit 1
    assert command.main(base + ['--law', 'gradient', '--model-file', str(measured)]) == 1
    assert 'has no state space' in capsys.readouterr().err


def test_the_script_estimates_from_two_trial_bags(loop, load_script, tmp_path, capsys):
    from ilc_motion.synthetic import write_trial_bag
    from ilc_motion_common.array_codec import PHASE_LFFC
    sim, _, pd, _ = loop
    ref = make_reference('printer', duration_s=4.0, stroke_m=0.1, move_time_s=0.2,
                         dwell_s=0.5, start_m=0.0, dt=DT)
    du = _multisine(ref.n, np.arange(1, 51) * 1.0, 0.05)
    trials = [simulate_closed_loop(sim, ref, pd, x, trial=k)
              for k, x in ((3, np.zeros(ref.n)), (4, du))]
    bags = [write_trial_bag(tmp_path / f'trial_{k}', k, t['r'], t['y'], DT,
                            delta_u=t['u_ff'], u_fb=t['u_fb'])
            for k, t in zip((3, 4), trials)]
    script = load_script('estimate_frequency_response')
    out = tmp_path / 'frf.npz'
    assert script.main([str(bags[0]), str(bags[1]), '--out', str(out),
                        '--segment-samples', '1000', '--plot', str(tmp_path / 'frf.png')]) == 0
    assert 'trials 3 -> 4' in capsys.readouterr().out
    got = load_frequency_response(out)
    want = estimate_from_trials(trials[0], trials[1], DT, segment_samples=1000)
    np.testing.assert_allclose(got.response, want.response, rtol=1e-9, atol=0)
    band = (got.freqs_hz >= 2.0) & (got.freqs_hz <= 50.0) & got.reliable()
    assert band.sum() >= 40          # the excited band is coherent (the bags' figures)
    assert (tmp_path / 'frf.png').stat().st_size > 10000
    lffc = write_trial_bag(tmp_path / 'lffc', 5, trials[1]['r'], trials[1]['y'], DT,
                           u_fb=trials[1]['u_fb'], u_lffc=du, phase=PHASE_LFFC)
    assert script.main([str(bags[0]), str(lffc), '--out', str(tmp_path / 'no.npz')]) == 1
    assert 'LFFC trial' in capsys.readouterr().err
