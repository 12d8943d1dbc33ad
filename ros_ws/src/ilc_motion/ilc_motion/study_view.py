"""The design study of analyze_convergence for any model and every law: the command's
view of :mod:`ilc_controller.design_study` (a table, JSON, a plot).

Used when the design is not the slider's PD-type learning circle: a user's model file
(``--model-file``, any law, pd_type included), ``--law all``, or the model-free law. The
loop is the model file's (plant and controller), else the configured rigid slider with
its PD (friction left out); ``--true-model-file`` a model file: the loop the laws are
predicted on; a measured frequency response (.npz): each law's per-frequency iteration
factor on it where it is coherent (pd_type: its learning circle |H_Q|²·|1 − L·P̂|; the
laws with an LTI design model: ``law_convergence.law_frequency_gain``), > 1 flags the law.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

from ilc_controller.design_study import FLAGGED_VERDICTS, DesignStudy, study
from ilc_controller.laws import LAWS, settings_from_params
from ilc_model.frequency_response import FREQUENCY_RESPONSE_SUFFIX, load_frequency_response
from ilc_model.model_file import load_loop, loop_from_mapping, read_document

__all__ = ['uses_study', 'study_analysis', 'ALL_LAWS']

#: ``--law all``: study every law.
ALL_LAWS = 'all'


def _is_rigid_slider(path: Path) -> bool:
    if path.suffix.lower() in ('.pkl', '.pickle', FREQUENCY_RESPONSE_SUFFIX):
        return False
    doc = read_document(path)
    return isinstance(doc, dict) and 'rigid_slider' in doc


def _measured(name: str, settings: Any, loop: Any, frf: Any,
              threshold: float) -> tuple[str, bool]:
    """One line on law ``name``'s iteration factor on the measured ``frf``, and whether
    it exceeds 1 where the response is coherent.
    """
    import numpy as np

    from ilc_controller.law_convergence import law_frequency_gain
    from ilc_controller.learning_circles import measured_learning_circle
    from ilc_controller.design_study import law_on_loop
    mask = frf.reliable(threshold)
    if not np.any(mask):
        return f'measured {frf.name}: no frequency with coherence >= {threshold:g}', False
    if name == 'pd_type':
        f, _, curve = measured_learning_circle(settings, frf, threshold)
    elif name in ('norm_optimal', 'gradient', 'inverse'):
        f = frf.freqs_hz[mask]
        curve = np.abs(law_frequency_gain(law_on_loop(name, settings, loop, loop.dt), frf, f))
    else:
        return f'measured {frf.name}: {name} has no frequency view (not checked)', False
    worst = int(np.argmax(curve))
    grows = bool(curve[worst] > 1.0)
    return (f'measured {frf.name}: {name} iteration factor max {curve[worst]:.4f} at '
            f'{f[worst]:.4g} Hz over {f.size} coherent frequencies'
            f'{" (> 1: components there grow)" if grows else ""}'), grows


def uses_study(d: dict[str, Any]) -> bool:
    """The resolved design ``d`` goes to the design study (module docstring)."""
    if d['law'] in (ALL_LAWS, 'model_free'):
        return True
    return d['model_file'] is not None and not _is_rigid_slider(Path(d['model_file']))


def study_analysis(d: dict[str, Any], args: argparse.Namespace,
                   make_result: Callable[..., Any], error: type[Exception]) -> Any:
    """The study of ``d`` as a ``DesignAnalysis`` (``make_result``: its class; ``error``:
    the command's ConfigError).
    """
    dt = d['dt']
    try:
        if d['model_file'] is not None:
            loop = load_loop(d['model_file'], dt)
        else:
            loop = loop_from_mapping(d['design_document'], dt, 'the configured rigid slider')
        true_loop, measured = None, None
        if d['true_model_file'] is not None:
            if Path(d['true_model_file']).suffix.lower() == FREQUENCY_RESPONSE_SUFFIX:
                measured = load_frequency_response(d['true_model_file'])
                measured.check_dt(dt)
            else:
                true_loop = load_loop(d['true_model_file'], dt)
        names = LAWS if d['law'] == ALL_LAWS else (d['law'],)
        settings = {name: settings_from_params(name, d['learner']) for name in names}
        result: DesignStudy = study(loop, d['reference'].position, names, settings, true_loop,
                                    iterations=args.law_iterations,
                                    n_lift=min(args.n_lift, d['reference'].position.size),
                                    noise_std_m=d['noise_std_m'])
    except (ValueError, KeyError, OSError) as exc:
        raise error(str(exc)) from None
    lines = result.table().splitlines()
    bad = [f'{s.law}: {s.verdict}' for s in result.laws if s.verdict in FLAGGED_VERDICTS]
    if measured is not None:
        for name in names:
            line, grows = _measured(name, settings[name], loop, measured, args.min_coherence)
            lines.append(line)
            if grows:
                bad.append(f'{name}: measured iteration factor > 1')
    if bad:
        verdict = 'FLAGGED design: ' + '; '.join(bad)
    else:
        verdict = 'design OK (' + '; '.join(f'{s.law}: {s.verdict}' for s in result.laws) + ')'
    return make_result(lines, bool(bad), verdict, result,
                       lambda path: result.plot(path))
