"""Law settings checked against the sample time, the trial and the plant (pure: numpy).

``check_settings(law, settings, dt, n, plant)`` lists what cannot work, each as a
:class:`Refusal` naming the learner parameter as the user writes it
(``ilc_learner.inverse_q_cutoff_hz``), the bound and a value that works:

- a Q-filter cut-off (``q_cutoff_hz`` of pd_type, ``inverse_q_cutoff_hz``) at or above
  the Nyquist frequency 0.5/dt;
- the model-free step β at or beyond its stability bound. The update is
  Δu_{k+1} = Δu_k + β Pᵀe_k (Pᵀe_k measured by the excitation trial; exact for an LTI
  loop without noise), and e = r − y with y = P Δu + (the rest), so
  e_{k+1} = (I − β P Pᵀ) e_k: along the i-th singular direction of the lifted P the
  error is multiplied by 1 − β σᵢ², which stays in (−1, 1) for every i iff
  0 < β < 2/σ_max². σ_max (on N samples) is at most the H∞ norm of P and tends to it
  for long trials: the bound given is 2/σ² with σ the larger of the H∞ norm and the
  power-iteration estimate on N samples (:func:`model_free_step_bound`);
- ``learning_signal: feedback`` (learning from u_fb) when the loop has no feedback
  controller (u_fb ≡ 0: nothing is learned);
- a lead ``lead_samples`` >= the trial length N;
- pd_type with kp = kd_s = 0 (L = 0: nothing is learned);
- a model-free excitation amplitude at or above the current limit (the excitation
  trial would be clipped: its estimate of Pᵀe would be wrong).

``derived_defaults(law, dt, n, plant)`` gives what follows from the model: the
model-free step (half its bound), a Q cut-off (:func:`suggested_q_cutoff_hz`: twice
the loop's -3 dB bandwidth, at most 0.4 × Nyquist) and the pd_type lead (the loop's
relative degree in samples).

The closed loop Δu [A] → y [m] is a ``laws.DesignModel`` (LTI); ``PlantKnowledge``
says what is known of it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .laws import param_name

__all__ = ['Refusal', 'DerivedDefault', 'PlantKnowledge', 'check_settings', 'derived_defaults',
           'model_free_step_bound', 'loop_bandwidth_hz', 'suggested_q_cutoff_hz',
           'relative_degree', 'LEARNER']

#: The prefix of the learner's parameters in an experiment (``--set ilc_learner.x=v``).
LEARNER = 'ilc_learner.'
#: A suggested Q cut-off is at most this fraction of the Nyquist frequency.
Q_NYQUIST_FRACTION = 0.4
#: A suggested Q cut-off is this multiple of the loop's -3 dB bandwidth.
Q_BANDWIDTH_FACTOR = 2.0


@dataclass(frozen=True)
class PlantKnowledge:
    """What is known of the loop: ``model`` the LTI closed loop Δu [A] → y [m] (a
    ``DesignModel``; None: unknown), ``has_feedback`` whether a feedback controller
    closes it (None: unknown), ``where`` where the model came from (for messages).
    """

    model: Any = None
    has_feedback: bool | None = None
    where: str = 'the design model'


@dataclass(frozen=True)
class Refusal:
    """A setting that cannot work: ``param`` (learner parameter name), its ``value``,
    the ``bound`` it must meet (text), a ``suggestion`` that works, its ``unit``.
    """

    param: str
    value: Any
    bound: str
    suggestion: Any
    unit: str = ''
    prefix: str = LEARNER

    @property
    def setting(self) -> str:
        return self.prefix + self.param

    def line(self) -> str:
        """``<setting> = <value> <unit> must be <bound> (try <suggestion> <unit>)``."""
        unit = f' {self.unit}' if self.unit else ''
        return (f'{self.setting} = {_fmt(self.value)}{unit} must be {self.bound} '
                f'(try {_fmt(self.suggestion)}{unit})')


@dataclass(frozen=True)
class DerivedDefault:
    """A value of learner parameter ``param`` derived from the model, and why."""

    param: str
    value: Any
    reason: str


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def _round2(x: float) -> float:
    """``x`` to two significant digits (a value a user would write)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f'{x:.2g}')


def model_free_step_bound(model: Any, n: int) -> tuple[float, float]:
    """(2/σ² [A²/m²], σ [m/A]): the model-free step's stability bound on ``n`` samples,
    σ = max(H∞ norm, power-iteration ‖P‖ on n samples) (module docstring).
    """
    sigma = max(float(model.hinf_norm()), float(model.operator_norm(int(n))))
    return (math.inf if sigma == 0.0 else 2.0 / sigma ** 2), sigma


def loop_bandwidth_hz(model: Any) -> float | None:
    """The lowest frequency [Hz] where |P| falls 3 dB below its low-frequency gain
    (None: |P(0)| = 0, or it never does before Nyquist).
    """
    nyquist = 0.5 / model.dt
    f = np.logspace(math.log10(nyquist) - 5.0, math.log10(nyquist), 3000)
    mag = np.abs(model.frequency_response(f))
    if mag[0] == 0.0:
        return None
    below = np.flatnonzero(mag < mag[0] / math.sqrt(2.0))
    return float(f[below[0]]) if below.size else None


def suggested_q_cutoff_hz(dt: float, model: Any = None) -> tuple[float, str]:
    """(cut-off [Hz], reason): twice the loop's -3 dB bandwidth, at most
    0.4 × Nyquist (no model or bandwidth: 0.4 × Nyquist); two significant digits.
    """
    cap = Q_NYQUIST_FRACTION * 0.5 / dt
    bw = loop_bandwidth_hz(model) if model is not None else None
    if bw is None:
        return _round2(cap), f'{Q_NYQUIST_FRACTION:g} × the Nyquist frequency {0.5 / dt:g} Hz'
    value = min(Q_BANDWIDTH_FACTOR * bw, cap)
    return _round2(value), (f'{Q_BANDWIDTH_FACTOR:g} × the loop bandwidth {bw:.3g} Hz, at '
                            f'most {Q_NYQUIST_FRACTION:g} × Nyquist ({cap:g} Hz)')


def relative_degree(model: Any, horizon: int = 1000) -> int | None:
    """Samples until the loop's impulse response first moves (its first non-zero Markov
    parameter; None: none in ``horizon`` samples).
    """
    h = np.asarray(model.markov(horizon), float)
    scale = float(np.max(np.abs(h))) if h.size else 0.0
    nz = np.flatnonzero(np.abs(h) > 1e-9 * scale) if scale > 0.0 else np.zeros(0, int)
    return int(nz[0]) if nz.size else None


def _q_checks(law: str, settings: Any, dt: float, plant: PlantKnowledge) -> list[Refusal]:
    nyquist = 0.5 / dt
    out = []
    for f in dataclasses.fields(settings):
        if not f.name.endswith('cutoff_hz'):
            continue
        value = getattr(settings, f.name)
        if value > 0.0 and value >= nyquist:
            out.append(Refusal(param_name(law, f.name), value,
                               f'below the Nyquist frequency {nyquist:g} Hz at dt = {dt:g} s',
                               suggested_q_cutoff_hz(dt, plant.model)[0], 'Hz'))
    return out


def _model_free_checks(settings: Any, n: int | None, plant: PlantKnowledge,
                       current_limit_a: float) -> list[Refusal]:
    out = []
    if plant.model is not None and n:
        bound, sigma = model_free_step_bound(plant.model, n)
        if settings.step_size >= bound:
            out.append(Refusal(
                'model_free_step_size', settings.step_size,
                f'below the stability bound 2/‖P‖² = {bound:.3g} A²/m² of {plant.where} '
                f'(‖P‖ = {sigma:.3g} m/A)', _round2(bound / 2.0), 'A²/m²'))
    if 0.0 < current_limit_a < math.inf and settings.excitation_a >= current_limit_a:
        from .laws import ModelFreeSettings
        default = ModelFreeSettings.excitation_a
        out.append(Refusal('model_free_excitation_a', settings.excitation_a,
                           f'below the current limit {current_limit_a:g} A',
                           default if default < current_limit_a else
                           _round2(0.1 * current_limit_a), 'A'))
    return out


def _pd_type_checks(settings: Any, n: int | None, plant: PlantKnowledge) -> list[Refusal]:
    out = []
    if settings.learning_signal == 'feedback' and plant.has_feedback is False:
        out.append(Refusal('learning_signal', settings.learning_signal,
                           f"'error' when the loop has no feedback controller ({plant.where} "
                           'has none: u_fb = 0, nothing would be learned)', 'error'))
    if n is not None and settings.lead_samples >= n:
        rd = relative_degree(plant.model) if plant.model is not None else None
        suggestion = min(rd if rd is not None else 1, max(n - 1, 0))
        out.append(Refusal('lead_samples', settings.lead_samples,
                           f'below the trial length N = {n} samples', suggestion, 'samples'))
    if settings.kp == 0.0 and settings.kd_s == 0.0:
        from .ilc import ILCSettings
        out.append(Refusal('kp', settings.kp, 'non-zero, or kd_s non-zero (with kp = kd_s = 0 '
                           'the learning operator is 0: nothing would be learned)',
                           ILCSettings.kp))
    return out


def check_settings(law: str, settings: Any, dt: float, n: int | None,
                   plant: PlantKnowledge | None = None,
                   current_limit_a: float = math.inf) -> list[Refusal]:
    """Every refusal of law ``law``'s ``settings`` (``laws.LAW_SETTINGS[law]``) for trials
    of ``n`` samples (None: unknown) at ``dt`` [s] on ``plant`` (module docstring);
    empty = nothing known to be wrong. ``current_limit_a`` [A] (0 or inf: none).
    """
    plant = plant or PlantKnowledge()
    out = _q_checks(law, settings, dt, plant)
    if law == 'model_free':
        out += _model_free_checks(settings, n, plant, current_limit_a)
    elif law == 'pd_type':
        out += _pd_type_checks(settings, n, plant)
    return out


def derived_defaults(law: str, dt: float, n: int | None,
                     plant: PlantKnowledge | None = None) -> list[DerivedDefault]:
    """Settings of law ``law`` that follow from the model (none without one): the
    model-free step (half its bound), the Q cut-off, the pd_type lead.
    """
    plant = plant or PlantKnowledge()
    model = plant.model
    if model is None:
        return []
    out = []
    if law == 'model_free' and n:
        bound, sigma = model_free_step_bound(model, n)
        out.append(DerivedDefault('model_free_step_size', _round2(bound / 2.0),
                                  f'half the stability bound 2/‖P‖² = {bound:.3g} A²/m² '
                                  f'(‖P‖ = {sigma:.3g} m/A, {plant.where})'))
    q, why = suggested_q_cutoff_hz(dt, model)
    if law in ('pd_type', 'inverse'):
        out.append(DerivedDefault(param_name(law, 'q_cutoff_hz'), q, why))
    if law == 'pd_type':
        rd = relative_degree(model)
        if rd is not None:
            out.append(DerivedDefault('lead_samples', rd, f"the loop's relative degree: its "
                                      f'impulse response first moves {rd} sample(s) after Δu'))
    return out
