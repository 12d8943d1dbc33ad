"""The analysis of a model-based learning law (every law but pd_type): the lifted
iteration for the design model and the true one (the configured plant, or
--true-model-file), its stationary learning circle where both are LTI, and the law
run on the numpy closed loop of the configured plant (friction and disturbance
included) for the predicted max|e| [m] per trial.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ilc_controller.law_convergence import analyze_law, law_frequency_gain
from ilc_controller.learning_circles import default_frequency_grid
from ilc_controller.laws import make_law
from ilc_model.frequency_response import FrequencyResponse
from ilc_model.pd_loop import FrictionLinearisation, closed_loop_lti

from .design_config import ConfigError
from .design_plots import plot_law
from .design_result import DesignAnalysis, load_true_model, measured_line

__all__ = ['analyze_other_law']


def analyze_other_law(d: dict[str, Any], args: argparse.Namespace) -> DesignAnalysis:
    """Analysis of a model-based law: lifted iteration for the design model and the
    true one (the configured plant, or --true-model-file), and the law run on the
    numpy closed loop of the configured plant (friction, disturbance included).
    """
    dt, name = d['dt'], d['law']
    try:
        design, design_text = _design_model(d)
        limit = d['current_limit_a'] if d['current_limit_a'] > 0 else math.inf
        law = make_law(name, d['law_settings'], design, dt, limit)
        if d['true_model_file'] is not None:
            true_model = load_true_model(d, name)
        elif getattr(design, 'ltv', False):
            true_model = FrictionLinearisation(d['plant'], dt, d['pd_kp'], d['pd_kd'])
        else:
            true_model = closed_loop_lti(d['plant'], dt, d['pd_kp'], d['pd_kd'])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    ref = d['reference']
    n = min(args.n_lift, ref.n)
    rd = np.asarray(ref.velocity, float)
    moving = np.flatnonzero(rd != 0.0)
    i0 = max(0, min((int(moving[0]) if moving.size else 0) - 10, ref.n - n))
    lti_design = design if not getattr(design, 'ltv', False) else None
    measured = true_model if isinstance(true_model, FrequencyResponse) else None
    report = analyze_law(
        make_law(name, d['law_settings'], design, dt),
        lti_design or design,
        None if measured is not None else true_model,
        n,
        v=rd[i0 : i0 + n],
    )
    configured = f'{d["model"]} (configured, PD {d["pd_kp"]:g}/{d["pd_kd"]:g})'
    lines = [
        f'learning law {name} ({d["law_settings"]}); design model: {design_text}; true plant: '
        f'{d["true_model_file"] or configured}; '
        f'dt = {dt:g} s; window from t = {i0 * dt:g} s',
        report.summary(),
    ]
    if name == 'constrained' and math.isfinite(limit):
        lines.append(f'note: the {limit:g} A limit makes the constrained update non-linear: '
                     'the lifted figures are its step where no limit is active; the '
                     'predicted trials include the limit')
    freq = _learning_circle(law, design, true_model, measured, dt, args, lines)
    peaks = [] if args.no_predict else _predicted_peaks(d, law, args, lines)
    diverged = len(peaks) > 1 and (not math.isfinite(peaks[-1]) or peaks[-1] > peaks[0])
    circle = freq is not None and float(np.max(np.abs(freq[2]))) > 1.0 + 1e-9
    flagged, verdict = _law_verdict(report, diverged, circle)
    plot = None
    if peaks or freq is not None:

        def plot(path: Path) -> None:
            plot_law(name, freq, peaks, path, measured is not None)

    return DesignAnalysis(lines, flagged, verdict, report, plot)


def _law_verdict(report: Any, diverged: bool, circle: bool) -> tuple[bool, str]:
    """(flagged, the verdict line) of a law's analysis: flagged when the lifted iteration
    diverges, the predicted error grows or the learning circle exceeds 1.
    """
    if not (report.flagged or diverged or circle):
        return False, f'design OK ({(report.true or report.design).verdict})'
    why = (
        'the lifted iteration diverges'
        if report.flagged
        else 'the predicted error grows'
        if diverged
        else 'learning circle > 1 for the true model: growth on long trials'
    )
    return True, f'FLAGGED design ({why}): do not run it as is'


def _design_model(d: dict[str, Any]) -> tuple[Any, str]:
    """The law's design model (the model file, else the configured rigid slider) and
    its description. Raises ValueError for a bad model file.
    """
    from ilc_controller.laws import document_model, model_from_file

    dt, name = d['dt'], d['law']
    if d['model_file'] is not None:
        design = model_from_file(name, d['model_file'], dt)
        design_text = f'model file {d["model_file"]}'
    else:
        doc = d['design_document']
        design = document_model(name, doc, dt, 'the configured rigid slider')
        design_text = (
            f'rigid slider of the configured slider_sim (mass '
            f'{doc["rigid_slider"]["mass_kg"]:g} kg), PD {doc["pd"]["kp_a_per_m"]:g}/'
            f'{doc["pd"]["kd_as_per_m"]:g}'
        )
    if getattr(design, 'ltv', False):
        design_text += ', friction linearised along each trial (LTV)'
    return design, design_text


def _learning_circle(law: Any, design: Any, true_model: Any, measured: Any, dt: float,
                     args: argparse.Namespace, lines: list[str]) -> Any:
    """(freqs [Hz], design λ, true λ) of the stationary learning circle, or None where
    it is not drawn (an LTV design model); its report lines go to ``lines``.
    """
    freq = None
    if measured is not None and getattr(design, 'ltv', False):
        lines.append(
            'learning circle on the measured response: not for an LTV design model '
            '(friction linearised along each trial); give an LTI model_file'
        )
    elif measured is not None:
        f = measured.freqs_hz[measured.reliable(args.min_coherence)]
        if f.size:
            freq = (f, law_frequency_gain(law, design, f), law_frequency_gain(law, measured, f))
        lines.append(measured_line(measured, f, np.abs(freq[2]) if freq else f, args))
    elif not getattr(design, 'ltv', False) and not isinstance(true_model, FrictionLinearisation):
        f = default_frequency_grid(dt)
        freq = (f, law_frequency_gain(law, design, f), law_frequency_gain(law, true_model, f))
        for label, lam in (('design', freq[1]), ('true', freq[2])):
            i = int(np.argmax(np.abs(lam)))
            lines.append(
                f'learning circle (stationary, long trial), {label} model: max |lambda| = '
                f'{float(np.abs(lam[i])):.6f} at {f[i]:.4g} Hz'
            )
    else:
        lines.append(
            'learning circle: not drawn for an LTV design model (friction linearised '
            'along each trial); see the lifted figures and the prediction'
        )
    return freq


def _predicted_peaks(d: dict[str, Any], law: Any, args: argparse.Namespace,
                     lines: list[str]) -> list[float]:
    """max|e| [m] of trials 0.. of ``law`` on the numpy closed loop of the configured
    plant (stops early on divergence); its report line goes to ``lines``.
    """
    from ilc_controller.closed_loop import simulate_closed_loop
    from ilc_controller.pd import PDController
    from ilc_model.simulation import SliderSimulation

    ref = d['reference']
    sim = SliderSimulation(
        d['plant'], d['dt'], disturbance=d['disturbance'],
        initial_position_m=d['initial_position_m'], current_limit_a=d['sim_current_limit_a']
    )
    pd = PDController(d['pd_kp'], d['pd_kd'])
    du = np.zeros(ref.n)
    peaks: list[float] = []
    for k in range(args.law_iterations + 1):
        trial = simulate_closed_loop(sim, ref, pd, du, trial=k)
        peaks.append(float(np.max(np.abs(trial['e']))))
        if k == args.law_iterations or not math.isfinite(peaks[-1]) or peaks[-1] > 1.0:
            break
        du = law.update(du, trial)
    lines.append(
        f'predicted max|e| on the numpy closed loop ({d["model"]} plant, Coulomb '
        f'friction, disturbance and the drive\'s {d["sim_current_limit_a"]:g} A limit '
        f'included), trials 0..{len(peaks) - 1}: '
        + ', '.join(f'{x:.3e}' for x in peaks)
        + ' m'
    )
    return peaks
