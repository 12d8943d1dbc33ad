"""Robustness study: the learning laws, designed on a nominal model, analysed on many
perturbed "true" models (pure numpy / python-control, no rclpy).

A study spec (YAML mapping; ``load_study``):

    model:                          # a model document (ilc_controller.model_file): plant
      plant: {num: [0.0274], den: [8.9e-12, 1.29e-5, 7.65e-4, 0.0]}   # [, controller]
      controller: {num: [0.1, 5.0], den: [0.001, 1.0]}                 # or rigid_slider + pd
    perturb:                        # dotted key path into `model` → its distribution
      plant.num.0: {relative: 0.2}          # uniform within ±20 % of the nominal value
      plant.den.1: {uniform: [1.0e-5, 1.6e-5]}
      plant.a.1.1: {normal: [0.99, 0.001]}  # mean, standard deviation
    samples: 200                    # M perturbed models
    seed: 1
    dt: 0.001                       # optional: trial sample time [s]
    settings:                       # optional: fields of a law's settings dataclass
      model_free: {step_size: 20.0} # (laws.LAW_SETTINGS; the others keep their defaults)

Sample i's parameters come from ``numpy.random.default_rng([seed, i])``, drawn in the
order of ``perturb``: they depend on (seed, i) only, never on which process ran it or
in which order. Every law is built once on the NOMINAL model with its settings
(``laws.LAW_SETTINGS[name](**settings[name])``, its defaults without; norm_optimal on a
rigid_slider file is linearised along the trial, LTV, as ``laws.default_model``) and
analysed on each sample's model by the design study's lifted iteration
(``design_study.lifted_iteration``: the law's own update through the sample's
``FeedbackLoop``, n_lift samples). pd_type learning from the PD output ('feedback', its
default) takes the loop's u_fb = −C·P/(1 + C·P)·Δu (rigid_slider: −K x of the sampled PD
loop); a document without a controller has no u_fb, and the law is reported as not
analysable there. model_free runs its excitation trial on the sample's loop, linear and
noise-free (measurement noise and friction, which would blur its estimate, are not
modelled).

Execution (``run_study``): samples in chunks on a local process pool (``workers``,
default ``os.cpu_count()``; 1 = in this process) or, with ``scheduler`` (a dask
scheduler address such as 'tcp://127.0.0.1:8786'), on a dask.distributed cluster
(``client.map`` over the same chunk function). The same seed gives the same table.
"""

from __future__ import annotations

import math
import os
import pickle
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ilc_model.model_file import loop_from_mapping, rigid_slider_source

from .law_convergence import LawPrediction, analyze_law, law_prediction
from .design_study import dead_inputs, law_on_loop, lifted_iteration
from .laws import LAWS, LTV_LAWS, make_law
from .robustness_report import LawSummary, SampleOutcome, StudyResult, summarise
from .robustness_spec import (DISTRIBUTIONS, Perturbation, Study, StudyError, draw_parameters,
                              load_study, perturbed_document, study_from_mapping)

__all__ = ['StudyError', 'Perturbation', 'Study', 'study_from_mapping', 'load_study',
           'draw_parameters', 'perturbed_document', 'run_study', 'run_chunk', 'StudyResult',
           'LawSummary', 'SampleOutcome', 'DISTRIBUTIONS']


# ------------------------------------------------------------------ the models
@dataclass(frozen=True)
class _Models:
    """One model document's loop (``ilc_model.loop.FeedbackLoop``: Δu → y, Δu → u_fb)
    and, for a rigid slider, its friction-linearised LTV source.
    """

    loop: Any
    ltv: Any = None


def _models(doc: Mapping[str, Any], dt: float, where: str, base: Path | None) -> _Models:
    """The maps of ``doc`` at ``dt`` [s]; ModelFileError (a ValueError) when it fails."""
    loop = loop_from_mapping(doc, dt, where, base)
    ltv = rigid_slider_source(doc, dt, True, where) if 'rigid_slider' in doc else None
    return _Models(loop, ltv)


def _design_laws(study: Study, names: Sequence[str], nominal: _Models,
                 dt: float) -> dict[str, Any]:
    """Each law with the study's settings, built on the nominal model (norm_optimal on a
    rigid slider: LTV, as the learner builds it).
    """
    out = {}
    for name in names:
        if name in LTV_LAWS and nominal.ltv is not None:
            out[name] = make_law(name, study.law_settings(name), nominal.ltv, dt)
        else:
            out[name] = law_on_loop(name, study.law_settings(name), nominal.loop, dt)
    return out


def _predict(law: Any, true: _Models, n_lift: int) -> LawPrediction:
    """The lifted iteration of ``law`` (designed on the nominal model) on ``true``: the
    law's own update through the true loop's maps (``design_study.lifted_iteration``;
    model_free with its excitation trial on the true loop, linear and noise-free).
    """
    if getattr(law, 'signal_key', '') == 'u_fb' and not true.loop.has_feedback:
        raise ValueError('learning from the PD output needs the controller, and the model '
                         'has none (set learning from the error)')
    if getattr(getattr(law, 'source', None), 'ltv', False):
        report = analyze_law(law, true.loop.to_output, true.ltv, n_lift)
        assert report.true is not None
        return report.true
    m = lifted_iteration(law, true.loop, n_lift)
    p = true.loop.to_output.lifted(n_lift)
    return law_prediction(true.loop.name, m, p, dead_inputs(p))


def _outcome(index: int, params: tuple[tuple[str, float], ...], laws: Mapping[str, Any],
             true: _Models | None, reason: str | None, n_lift: int) -> SampleOutcome:
    results: list[tuple[str, LawPrediction | None, str | None]] = []
    for name, law in laws.items():
        if true is None:
            continue
        try:
            results.append((name, _predict(law, true, n_lift), None))
        except (ValueError, np.linalg.LinAlgError) as exc:
            results.append((name, None, str(exc)))
    return SampleOutcome(index, params, reason, tuple(results))


#: this process's laws designed on the last nominal model: {key: laws} (one entry; the
#: laws' caches, e.g. norm_optimal's Riccati solution, depend on the nominal model only)
_DESIGNED: dict[bytes, dict[str, Any]] = {}


def _designed_laws(study: Study, laws: Sequence[str], dt: float) -> dict[str, Any]:
    key = pickle.dumps((study, dt, tuple(laws)))
    if key not in _DESIGNED:
        nominal = _models(study.model, dt, f'{study.where}: model', study.base)
        _DESIGNED.clear()
        _DESIGNED[key] = _design_laws(study, laws, nominal, dt)
    return _DESIGNED[key]


def run_chunk(study: Study, dt: float, laws: Sequence[str], n_lift: int,
              indices: Sequence[int]) -> list[SampleOutcome]:
    """The outcomes of samples ``indices`` (the unit of work of a pool or dask worker)."""
    designed = _designed_laws(study, laws, dt)
    out = []
    for i in indices:
        params = draw_parameters(study, i)
        try:
            true: _Models | None = _models(perturbed_document(study, params), dt,
                                           f'sample {i}', study.base)
            reason = None
        except ValueError as exc:
            true, reason = None, str(exc)
        out.append(_outcome(i, params, designed, true, reason, n_lift))
    return out


def _chunks(samples: int, parts: int) -> list[tuple[int, ...]]:
    size = max(1, math.ceil(samples / max(1, parts)))
    return [tuple(range(s, min(s + size, samples))) for s in range(0, samples, size)]


def _execute(study: Study, dt: float, laws: tuple[str, ...], n_lift: int, workers: int,
             scheduler: str | None) -> list[SampleOutcome]:
    if scheduler is not None:
        from distributed import Client
        try:
            client = Client(scheduler, timeout='10s')
        except (OSError, TimeoutError) as exc:
            raise StudyError(f'cannot reach the dask scheduler at {scheduler}: {exc}') from None
        with client:
            parts = 2 * max(1, len(client.scheduler_info().get('workers', {})))
            chunks = _chunks(study.samples, parts)
            futures = client.map(run_chunk, [study] * len(chunks), [dt] * len(chunks),
                                 [laws] * len(chunks), [n_lift] * len(chunks), chunks, pure=False)
            done = client.gather(futures)
    elif workers == 1:
        done = [run_chunk(study, dt, laws, n_lift, range(study.samples))]
    else:
        import multiprocessing
        chunks = _chunks(study.samples, 2 * workers)
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
            done = list(pool.map(run_chunk, [study] * len(chunks), [dt] * len(chunks),
                                 [laws] * len(chunks), [n_lift] * len(chunks), chunks))
    return sorted((o for chunk in done for o in chunk), key=lambda o: o.index)


def run_study(study: Study, dt: float | None = None, laws: Sequence[str] = LAWS,
              n_lift: int = 200, workers: int | None = None,
              scheduler: str | None = None) -> StudyResult:
    """Run ``study`` (module docstring) for trials at ``dt`` [s] (default the spec's):
    StudyError for a bad spec, an unusable nominal model or an unreachable scheduler.
    """
    step = dt if dt is not None else study.dt
    if step is None or not (math.isfinite(step) and step > 0.0):
        raise StudyError(f'{study.where}: give the trial sample time dt [s] > 0 (got {step!r})')
    names = tuple(laws)
    bad = [n for n in names if n not in LAWS]
    if bad or not names:
        raise StudyError(f'laws must be some of {list(LAWS)}, got {list(names)}')
    if isinstance(n_lift, bool) or not isinstance(n_lift, int) or n_lift < 4:
        raise StudyError(f'n_lift must be an integer >= 4, got {n_lift!r}')
    count = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise StudyError(f'workers must be an integer >= 1, got {workers!r}')
    try:
        nominal = _models(study.model, step, f'{study.where}: model', study.base)
        designed = _designed_laws(study, names, step)
    except ValueError as exc:
        raise StudyError(f'nominal model: {exc}') from None
    reference = _outcome(-1, (), designed, nominal, None, n_lift)
    outcomes = _execute(study, step, names, n_lift, count, scheduler)
    return summarise(study.samples, study.seed, step, n_lift, names,
                     tuple(p.describe() for p in study.perturb), reference, tuple(outcomes))
