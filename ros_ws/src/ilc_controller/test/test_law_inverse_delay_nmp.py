"""Inverse-model ILC on plants with a pure delay (a zero at z = 0) and with
non-minimum-phase zeros: on the exact model, gain 1 and no Q-filter remove the error
in one trial (issue 22, item 5).
"""
from __future__ import annotations

import control
import numpy as np
import pytest

from ilc_controller.law_convergence import law_frequency_gain
from ilc_controller.laws import InverseILC, InverseSettings
from ilc_controller.laws.inverse import StableInverse
from ilc_controller.laws.zeros import relative_degree, zeros_poles
from ilc_model.design_model import DesignModel
from ilc_model.pd_loop import closed_loop_lti
from ilc_model.slider import LinearFrictionPlant

TS = 0.01                      # s


def _design(sys: control.LTI, name: str) -> DesignModel:
    s = control.ss(sys)
    return DesignModel(s.A, np.ravel(s.B), np.ravel(s.C), float(np.squeeze(s.D)), TS, name=name)


def _arx(num_tail: tuple[float, ...] = (0.0,)) -> DesignModel:
    """Second-order ARX plant A(q) y = B(q) u (Ljung, System Identification, 2nd ed. 1999,
    §4.2): y_n = −a1 y_n−1 − a2 y_n−2 + b1 u_n−1 (na = 2, nb = 1, nk = 1: a one-sample
    delay), i.e. G(z) = b1 z / (z² + a1 z + a2), numerator [b1, 0], a zero AT the origin.
    Poles of a 2 Hz, ζ = 0.3 resonance sampled at 100 Hz; b1 gives unit DC gain.
    ``num_tail`` replaces the trailing 0 of the numerator (in units of b1).
    """
    wn, zeta = 2 * np.pi * 2.0, 0.3
    a1 = -2 * np.exp(-zeta * wn * TS) * np.cos(wn * np.sqrt(1 - zeta ** 2) * TS)
    a2 = np.exp(-2 * zeta * wn * TS)
    b1 = 1 + a1 + a2
    num = b1 * np.array((1.0,) + tuple(num_tail)) if num_tail else np.array([0.0, b1])
    return _design(control.tf(num, [1.0, a1, a2], TS), f'ARX num {list(num)}')


def _nmp_continuous() -> DesignModel:
    """ZOH at 100 Hz of (1 − s/20)/((s + 1)(s + 2)): the right-half-plane-zero plant
    form (1 − s/a)/((s + 1)(s + 2)) named in issue 22, a = 20 rad/s; discrete zero 1.222.
    """
    return _design(control.c2d(control.tf([-1 / 20.0, 1.0], [1.0, 3.0, 2.0]), TS, 'zoh'),
                   '(1 - s/20)/((s+1)(s+2)) ZOH')


def _nmp_discrete() -> DesignModel:
    """A discrete plant written as zeros and poles: zeros at 0 (a delay), 1.5 and the
    complex pair 0.4 ± 1.3j (|z| = 1.36), poles 0.8, 0.6 ± 0.3j, 0.9 ± 0.1j; delay 1.
    """
    zeros = [0.0, 1.5, 0.4 + 1.3j, 0.4 - 1.3j]
    poles = [0.8, 0.6 + 0.3j, 0.6 - 0.3j, 0.9 + 0.1j, 0.9 - 0.1j]
    num, den = np.real(np.poly(zeros)), np.real(np.poly(poles))
    return _design(control.tf(num * np.sum(den) / np.sum(num), den, TS), 'discrete NMP')


def _reference(n: int = 600) -> np.ndarray:
    """Minimum-jerk move 0 → 10 over 3 s, at rest 1.5 s before and after [m]."""
    s = np.clip((np.arange(n) * TS - 1.5) / 3.0, 0.0, 1.0)
    return 10.0 * s ** 3 * (10 - 15 * s + 6 * s ** 2)


def _trial_loop(law: InverseILC, model: DesignModel, r: np.ndarray,
                trials: int) -> tuple[list[float], np.ndarray]:
    """(max|e_k| for e_k = r − P Δu_k, k = 0 .. trials − 1 [m]; the last Δu [A])."""
    du = np.zeros(r.size)
    out = []
    for _ in range(trials):
        e = r - model.forward(du)
        out.append(float(np.max(np.abs(e))))
        du = law.update(du, {'e': e})
    return out, du


@pytest.mark.parametrize('tail, delay', [((0.0,), 1), ((1e-9,), 1), ((), 2), ((0.0, 0.0), 0)])
def test_delay_count_is_read_from_the_state_space(tail, delay):
    """Numerators [1, 0] (a zero at the origin) and [1, 1e-9] both have one sample of delay;
    [0, 1] two; [1, 0, 0] (D ≠ 0) none.
    """
    model = _arx(tail)
    assert relative_degree(model)[0] == delay
    inv = StableInverse(model, zero_radius=0.9)
    assert inv.advance == delay and inv.zeros_zpetc.size == 0
    assert inv.zeros_exact.size == 2 - delay
    u = np.sin(np.arange(400) * 0.05) * np.hanning(400)
    back = inv.apply(model.forward(u))
    np.testing.assert_allclose(back[:400 - delay], u[:400 - delay], rtol=0, atol=1e-12)


@pytest.mark.parametrize('make', [_arx, _nmp_continuous, _nmp_discrete])
def test_gain_one_on_the_exact_model_removes_the_error_in_one_trial(make):
    model = make()
    law = InverseILC(InverseSettings(gain=1.0, q_cutoff_hz=0.0), model, TS)
    assert law.inverse.zeros_zpetc.size == 0
    r = _reference()
    norms, du = _trial_loop(law, model, r, 4)
    assert max(norms[1:]) < 1e-9 * norms[0], norms
    floor = 1e-12 * norms[0]          # round-off: no further decrease to demand below it
    assert all(b < a or b < floor for a, b in zip(norms, norms[1:])), norms
    # the last samples (they act after the trial) hold the DC inverse of the resting end
    dc = float(np.real(model.frequency_response(np.zeros(1))[0]))
    np.testing.assert_allclose(du[-3:], r[-1] / dc, rtol=1e-9)


def test_zpetc_on_request_is_zero_phase_but_not_exact():
    """ZPETC of the zero z_u = 1.222: P·P̂⁻¹ = |e^{jω} − z_u|² / (1 − z_u)², real, 1 at DC
    but ~100 at Nyquist: gain 1 leaves error after one trial, and |λ| > 1 up there.
    """
    model = _nmp_continuous()
    law = InverseILC(InverseSettings(gain=1.0, q_cutoff_hz=0.0, nmp_method='zpetc'), model, TS)
    inv = law.inverse
    assert inv.zeros_zpetc.size == 1 and inv.zeros_anticausal.size == 0
    z_u = float(np.real(inv.zeros_zpetc[0]))
    f = np.array([0.0, 0.5 / TS])
    lam = law_frequency_gain(law, model, f)
    np.testing.assert_allclose(lam, [0.0, 1.0 - (1 + z_u) ** 2 / (1 - z_u) ** 2], atol=1e-9)
    norms, _ = _trial_loop(law, model, _reference(), 2)
    assert norms[1] > 1e-3 * norms[0], norms


@pytest.mark.parametrize('make', [_nmp_continuous, _nmp_discrete])
def test_frequency_view_of_the_stable_inversion(make):
    """P̂⁻¹·P = 1 on the unit circle; the rational form (b, a, advance) that
    law_convergence.law_frequency_gain reads is the same response, so λ = 1 − γ.
    """
    model = make()
    law = InverseILC(InverseSettings(gain=1.0, q_cutoff_hz=0.0), model, TS)
    inv = law.inverse
    f = np.linspace(0.0, 0.5 / TS, 201)
    h = inv.frequency_response(f)
    np.testing.assert_allclose(h * model.frequency_response(f), 1.0, rtol=0, atol=1e-9)
    zi = np.exp(-2j * np.pi * f * TS)
    rational = np.polyval(inv.b[::-1], zi) / np.polyval(inv.a[::-1], zi) * zi ** -inv.advance
    np.testing.assert_allclose(rational, h, rtol=1e-9)
    assert np.max(np.abs(law_frequency_gain(law, model, f))) < 1e-9


def test_the_flexible_loop_keeps_its_zero_at_the_origin():
    """The Table-1 flexible closed loop has a zero at z ≈ 0 (a fast mode, pole ≈ 0,
    cancels it): delay 1, so P·P̂⁻¹ is real (ZPETC, zero phase), not z·(real).
    """
    dt = 1e-3
    model = closed_loop_lti(LinearFrictionPlant.flexible(), dt, 207.8, 4.10)
    inv = StableInverse(model, zero_radius=0.9)
    f = np.linspace(1.0, 200.0, 50)
    zi = np.exp(-2j * np.pi * f * dt)
    rational = np.polyval(inv.b[::-1], zi) / np.polyval(inv.a[::-1], zi) * zi ** -inv.advance
    loop = rational * model.frequency_response(f)
    assert np.max(np.abs(np.angle(loop))) < 1e-6
    assert inv.advance == 4


def test_bad_nmp_method():
    with pytest.raises(ValueError, match='InverseSettings.nmp_method'):
        InverseSettings(nmp_method='exact')


def test_a_misread_delay_is_refused(monkeypatch):
    """A delay read one sample long (h_2 taken for the first Markov parameter) leaves a
    factorisation e^{jω}-far from the model: a ValueError, not a wrong inverse.
    """
    import ilc_controller.laws.zeros as zeros_module
    model = _nmp_continuous()
    assert zeros_poles(model).mismatch < 1e-12
    true_delay = zeros_module.relative_degree

    def one_long(m, rtol=zeros_module.MARKOV_RTOL):
        r, _ = true_delay(m, rtol)
        return r + 1, float(m.markov(r + 2)[r + 1])

    monkeypatch.setattr(zeros_module, 'relative_degree', one_long)
    with pytest.raises(ValueError, match='delay 2.*cannot invert'):
        zeros_poles(model)
