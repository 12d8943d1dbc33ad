"""Results of a robustness study (``robustness.run_study``): per sample, per law, the
table and the JSON form (pure Python).

Shares are of the models that were built and on which the law could be analysed;
models that failed to build (e.g. an unstable closed loop) and analyses that failed
are counted apart, with their reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .law_convergence import LawPrediction

__all__ = ['SampleOutcome', 'LawSummary', 'StudyResult', 'summarise']

_LIST = 10   # sample indices listed in the table at most


@dataclass(frozen=True)
class SampleOutcome:
    """One perturbed model: its index, parameters ((path, value)), the reason it could
    not be built (None when built) and per law (name, prediction or None, error or None).
    """

    index: int
    params: tuple[tuple[str, float], ...]
    failed: str | None
    results: tuple[tuple[str, LawPrediction | None, str | None], ...]


@dataclass(frozen=True)
class LawSummary:
    """One law over the samples: counts, the worst ρ and σ with their sample index
    (−1: none), the divergent samples and the failed analyses ((index, reason)).
    """

    law: str
    nominal: str
    analysed: int
    converged: int
    monotonic: int
    worst_rho: float
    worst_rho_sample: int
    worst_sigma: float
    worst_sigma_sample: int
    divergent: tuple[int, ...]
    failed: tuple[tuple[int, str], ...]

    @property
    def share_converged(self) -> float:
        """Share of the analysed models on which the law converges (not divergent)."""
        return self.converged / self.analysed if self.analysed else math.nan

    @property
    def share_monotonic(self) -> float:
        return self.monotonic / self.analysed if self.analysed else math.nan


def _summary(law: str, nominal: str, outcomes: tuple[SampleOutcome, ...]) -> LawSummary:
    preds: list[tuple[int, LawPrediction]] = []
    failed: list[tuple[int, str]] = []
    for o in outcomes:
        for name, pred, error in o.results:
            if name != law:
                continue
            if pred is not None:
                preds.append((o.index, pred))
            else:
                failed.append((o.index, error or 'failed'))
    i_rho = max(preds, key=lambda ip: ip[1].rho, default=(-1, None))
    i_sig = max(preds, key=lambda ip: ip[1].sigma, default=(-1, None))
    return LawSummary(
        law, nominal, len(preds), sum(p.verdict != 'divergent' for _, p in preds),
        sum(p.verdict == 'monotonic' for _, p in preds),
        i_rho[1].rho if i_rho[1] else math.nan, i_rho[0],
        i_sig[1].sigma if i_sig[1] else math.nan, i_sig[0],
        tuple(i for i, p in preds if p.verdict == 'divergent'), tuple(failed))


def _json_float(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _prediction_dict(pred: LawPrediction | None, error: str | None) -> dict[str, Any]:
    if pred is None:
        return {'error': error}
    return {'verdict': pred.verdict, 'rho': _json_float(pred.rho),
            'sigma': _json_float(pred.sigma), 'error_sigma': _json_float(pred.error_sigma)}


@dataclass(frozen=True)
class StudyResult:
    """A study's outcome: its settings, the nominal verdict of each law, the per-law
    summaries, the models that failed to build ((index, reason)) and every sample.
    """

    samples: int
    seed: int
    dt: float
    n_lift: int
    perturb: tuple[str, ...]
    nominal: SampleOutcome
    summaries: tuple[LawSummary, ...]
    build_failures: tuple[tuple[int, str], ...]
    outcomes: tuple[SampleOutcome, ...]

    @property
    def converges_everywhere(self) -> bool:
        """Every model was built and every law analysed on it converges on it."""
        return not self.build_failures and all(
            not s.divergent and not s.failed for s in self.summaries)

    def _params(self, index: int) -> str:
        o = self.outcomes[index] if 0 <= index < len(self.outcomes) else None
        if o is None or o.index != index:
            return ''
        return ', '.join(f'{p} = {v:.6g}' for p, v in o.params)

    def table(self) -> str:
        """The study as text: one row per law, then the worst cases and the failures."""
        lines = [f'robustness study: {self.samples} samples, seed {self.seed}, dt = {self.dt:g} s, '
                 f'n_lift = {self.n_lift}; laws designed on the nominal model',
                 *(f'  perturbed {p}' for p in self.perturb),
                 f'models that failed to build: {len(self.build_failures)} of {self.samples}']
        lines += [f'  sample {i}: {r}' for i, r in self.build_failures[:_LIST]]
        head = (f'{"law":<13} {"nominal":<21} {"converge":>16} {"monotonic":>16} '
                f'{"worst rho":>12} {"(sample)":>8} {"worst sigma":>12} {"(sample)":>8}')
        lines += ['', head, '-' * len(head)]
        for s in self.summaries:
            conv = f'{s.converged}/{s.analysed} {100 * s.share_converged:5.1f} %' \
                if s.analysed else 'n/a'
            mono = f'{s.monotonic}/{s.analysed} {100 * s.share_monotonic:5.1f} %' \
                if s.analysed else 'n/a'
            lines.append(f'{s.law:<13} {s.nominal:<21} {conv:>16} {mono:>16} '
                         f'{s.worst_rho:>12.8f} {s.worst_rho_sample:>8} '
                         f'{s.worst_sigma:>12.8f} {s.worst_sigma_sample:>8}')
        for s in self.summaries:
            if s.worst_rho_sample >= 0:
                lines.append(f'{s.law}: worst rho at sample {s.worst_rho_sample} '
                             f'({self._params(s.worst_rho_sample)})')
            if s.divergent:
                more = ', ...' if len(s.divergent) > _LIST else ''
                lines.append(f'{s.law}: divergent on {len(s.divergent)} model(s): samples '
                             + ', '.join(map(str, s.divergent[:_LIST])) + more)
            if s.failed:
                lines.append(f'{s.law}: not analysable on {len(s.failed)} model(s), e.g. sample '
                             f'{s.failed[0][0]}: {s.failed[0][1]}')
        return '\n'.join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The study as plain data for JSON (NaN as null)."""
        return {
            'samples': self.samples, 'seed': self.seed, 'dt': self.dt, 'n_lift': self.n_lift,
            'perturb': list(self.perturb),
            'nominal': {n: _prediction_dict(p, e) for n, p, e in self.nominal.results},
            'converges_everywhere': self.converges_everywhere,
            'laws': {s.law: {
                'nominal': s.nominal, 'analysed': s.analysed, 'converged': s.converged,
                'monotonic': s.monotonic, 'share_converged': _json_float(s.share_converged),
                'share_monotonic': _json_float(s.share_monotonic),
                'worst_rho': _json_float(s.worst_rho), 'worst_rho_sample': s.worst_rho_sample,
                'worst_sigma': _json_float(s.worst_sigma),
                'worst_sigma_sample': s.worst_sigma_sample, 'divergent': list(s.divergent),
                'failed': [{'sample': i, 'reason': r} for i, r in s.failed]}
                for s in self.summaries},
            'build_failures': [{'sample': i, 'reason': r} for i, r in self.build_failures],
            'outcomes': [{'sample': o.index, 'params': dict(o.params), 'failed': o.failed,
                          'laws': {n: _prediction_dict(p, e) for n, p, e in o.results}}
                         for o in self.outcomes],
        }


def summarise(samples: int, seed: int, dt: float, n_lift: int, laws: tuple[str, ...],
              perturb: tuple[str, ...], nominal: SampleOutcome,
              outcomes: tuple[SampleOutcome, ...]) -> StudyResult:
    """The ``StudyResult`` of the sample outcomes (sorted by index) and the nominal one."""
    verdicts = {n: (p.verdict if p is not None else f'n/a ({e})'[:21])
                for n, p, e in nominal.results}
    return StudyResult(samples, seed, dt, n_lift, perturb, nominal,
                       tuple(_summary(n, verdicts[n], outcomes) for n in laws),
                       tuple((o.index, o.failed) for o in outcomes if o.failed is not None),
                       outcomes)
