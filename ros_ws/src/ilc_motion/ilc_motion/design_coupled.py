"""The design analysis of a MIMO law over several joints on their coupled model.

The per-joint analysis (``design_law``) judges each joint's loop alone, with the MIMO
law built on that joint's model: not the law that runs. A MIMO law
(``ilc_controller.laws.MIMO_LAWS``) over several joints runs once over all of them on
the coupled model (the coupled model file, or the configured joints' rigid sliders,
PDs and slider_sim's ``force_coupling``, as the experiment writes it): this is the
lifted Δu iteration of that law on that model (``law_convergence.coupled_law_prediction``),
its verdict part of the design's.
"""
from __future__ import annotations

import argparse
import math
from typing import Any, Sequence

from .design_config import ConfigError

__all__ = ['coupled_analysis']


def _coupled_model(designs: Sequence[tuple[str, dict[str, Any]]]) -> tuple[Any, str]:
    """(the MimoModel of the joints, its description) for the first design's law."""
    from ilc_controller.laws import model_from_file
    from ilc_model.coupled_file import coupled_model, read_coupled
    d0 = designs[0][1]
    given = d0.get('given_model_file')
    if given is not None and read_coupled(given) is not None:
        return model_from_file(d0['law'], given, d0['dt']), f'model file {given}'
    doc = {'joints': [{'name': joint, **d['design_document']} for joint, d in designs],
           'force_coupling': list(d0.get('force_coupling') or [])}
    text = ('the configured joints, force coupling '
            f'{doc["force_coupling"] or "none"}')
    return coupled_model(doc, d0['dt'], 'the configured joints'), text


def coupled_analysis(designs: Sequence[tuple[str, dict[str, Any]]],
                     args: argparse.Namespace) -> tuple[list[str], bool, str] | None:
    """(report lines, flagged, verdict) of the MIMO law of ``designs`` (joint, design)
    over all their joints, None for another law or one joint; ConfigError for a model
    that does not fit.
    """
    from ilc_controller.joint_laws import mimo_joint_law
    from ilc_controller.law_convergence import coupled_law_prediction
    from ilc_controller.laws import MIMO_LAWS
    d0 = designs[0][1]
    if d0['law'] not in MIMO_LAWS or len(designs) < 2:
        return None
    joints = [joint for joint, _ in designs]
    n = min(int(args.n_lift), min(d['reference'].n for _, d in designs))
    try:
        model, text = _coupled_model(designs)
        law = mimo_joint_law(d0['law'], [d['law_settings'] for _, d in designs], joints,
                             model, d0['dt'], math.inf)
        pred, dead = coupled_law_prediction(law, model, n)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    line = (f'coupled model ({text}): law {d0["law"]} over joints {joints} at once, lifted '
            f'Δu iteration on N_lift = {n} samples per joint ({dead} dead per joint left '
            f'out): rho = {pred.rho:.6f}, sigma_max = {pred.sigma:.6f}, error-iteration '
            f'norm = {pred.error_sigma:.4f}: verdict {pred.verdict}')
    return [line], pred.verdict == 'divergent', pred.verdict
