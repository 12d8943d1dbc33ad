"""The spec of a robustness study (``robustness``): parsing, checking and the
per-sample draw (pure Python and numpy). The format is in ``robustness``'s docstring.

Sample i's parameters come from ``numpy.random.default_rng([seed, i])``, drawn in the
order of ``perturb``: a function of (seed, i) only.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .laws import LAW_SETTINGS, LAWS

__all__ = ['StudyError', 'Perturbation', 'Study', 'study_from_mapping', 'load_study',
           'draw_parameters', 'perturbed_document', 'walk', 'DISTRIBUTIONS']

#: distribution kinds of a ``perturb`` entry and the value each takes
DISTRIBUTIONS = {'uniform': '[lo, hi]', 'normal': '[mean, std]',
                 'relative': 'r (uniform within ±r·|nominal| of the nominal value)'}

_STUDY_KEYS = ('model', 'perturb', 'samples', 'seed', 'dt', 'settings')


class StudyError(ValueError):
    """A study spec that cannot be used (the message names the file and the key)."""


@dataclass(frozen=True)
class Perturbation:
    """One perturbed number: ``path`` into the model document, drawn uniform on
    [low, high] ('uniform', 'relative') or normal with mean ``low``, std ``high``.
    """

    path: str
    kind: str
    low: float
    high: float
    nominal: float

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == 'normal':
            return float(rng.normal(self.low, self.high))
        return float(rng.uniform(self.low, self.high))

    def describe(self) -> str:
        if self.kind == 'normal':
            return f'{self.path}: normal(mean {self.low:.6g}, std {self.high:.6g})'
        return (f'{self.path}: uniform [{self.low:.6g}, {self.high:.6g}] '
                f'(nominal {self.nominal:.6g})')


@dataclass(frozen=True)
class Study:
    """A parsed study spec (module docstring); ``base``: folder for model pickles."""

    model: Mapping[str, Any]
    perturb: tuple[Perturbation, ...]
    samples: int
    seed: int
    dt: float | None = None
    where: str = 'study'
    base: Path | None = None
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def law_settings(self, name: str) -> Any:
        """The settings dataclass of law ``name``: its defaults with ``settings[name]``."""
        return LAW_SETTINGS[name](**self.settings.get(name, {}))


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StudyError(f'{where} must be a finite number, got {value!r}')
    return float(value)


def walk(doc: Any, path: str, where: str) -> tuple[Any, Any]:
    """(container, key) of the number at the dotted ``path`` in ``doc``."""
    parts = path.split('.')
    node = doc
    for depth, part in enumerate(parts):
        here = '.'.join(parts[:depth + 1])
        if isinstance(node, Mapping):
            if part not in node:
                raise StudyError(f'{where}: perturb key {path!r}: the model has no {here!r} '
                                 f'(keys there: {sorted(map(str, node))})')
            key: Any = part
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise StudyError(f'{where}: perturb key {path!r}: {here!r} needs an index '
                                 f'0..{len(node) - 1}')
            key = int(part)
        else:
            raise StudyError(f'{where}: perturb key {path!r}: {".".join(parts[:depth])!r} is '
                             f'a number, not a mapping or a list')
        if depth == len(parts) - 1:
            return node, key
        node = node[key]
    raise StudyError(f'{where}: empty perturb key')  # pragma: no cover (split gives >= 1)


def _perturbation(where: str, path: Any, spec: Any, model: Mapping[str, Any]) -> Perturbation:
    if not isinstance(path, str) or not path:
        raise StudyError(f'{where}: perturb keys must be dotted paths such as plant.den.1, '
                         f'got {path!r}')
    here = f'{where}: perturb.{path}'
    container, key = walk(model, path, where)
    nominal = _number(f'{where}: model.{path} (the value to perturb)', container[key])
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise StudyError(f'{here} must be one of ' + ', '.join(
            f'{{{k}: {v}}}' for k, v in DISTRIBUTIONS.items()) + f'; got {spec!r}')
    kind, value = next(iter(spec.items()))
    if kind == 'relative':
        r = _number(f'{here}.relative', value)
        if r <= 0.0 or nominal == 0.0:
            raise StudyError(f'{here}.relative must be > 0 on a non-zero nominal value (nominal '
                             f'{nominal!r}, r {r!r}); use uniform or normal')
        return Perturbation(path, kind, nominal - r * abs(nominal), nominal + r * abs(nominal),
                            nominal)
    if not isinstance(value, list) or len(value) != 2:
        raise StudyError(f'{here}.{kind} must be {DISTRIBUTIONS[kind]}, got {value!r}')
    a, b = (_number(f'{here}.{kind}[{j}]', v) for j, v in enumerate(value))
    if (kind == 'uniform' and not a < b) or (kind == 'normal' and not b > 0.0):
        raise StudyError(f'{here}.{kind}: need ' + ('lo < hi' if kind == 'uniform' else 'std > 0')
                         + f', got {value!r}')
    return Perturbation(path, kind, a, b, nominal)


def _count(where: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise StudyError(f'{where} must be an integer >= {low}, got {value!r}')
    return value


def study_from_mapping(doc: Any, where: str = 'study', base: Path | None = None) -> Study:
    """A ``Study`` from a parsed spec (module docstring); StudyError naming the key."""
    if not isinstance(doc, Mapping):
        raise StudyError(f'{where}: top level must be a mapping with {", ".join(_STUDY_KEYS)}')
    unknown = sorted(set(map(str, doc)) - set(_STUDY_KEYS))
    if unknown:
        raise StudyError(f'{where}: unknown keys {unknown} (known: {", ".join(_STUDY_KEYS)})')
    for key in ('model', 'perturb'):
        if not isinstance(doc.get(key), Mapping) or not doc[key]:
            raise StudyError(f'{where}: {key} must be a non-empty mapping')
    model = copy.deepcopy(dict(doc['model']))
    perturb = tuple(_perturbation(where, p, s, model) for p, s in doc['perturb'].items())
    dt = None if doc.get('dt') is None else _number(f'{where}: dt', doc['dt'])
    if dt is not None and dt <= 0.0:
        raise StudyError(f'{where}: dt must be > 0 [s], got {dt!r}')
    return Study(model, perturb, _count(f'{where}: samples', doc.get('samples', 100), 1),
                 _count(f'{where}: seed', doc.get('seed', 0), 0), dt, where, base,
                 _settings(where, doc.get('settings')))


def _settings(where: str, doc: Any) -> dict[str, dict[str, Any]]:
    """The ``settings`` section, each law's fields checked by its dataclass."""
    if doc is None:
        return {}
    if not isinstance(doc, Mapping) or set(map(str, doc)) - set(LAWS):
        raise StudyError(f'{where}: settings must map law names ({", ".join(LAWS)}) to their '
                         f'fields, got {doc!r}')
    out = {}
    for name, fields in doc.items():
        try:
            if not isinstance(fields, Mapping):
                raise TypeError('not a mapping')
            LAW_SETTINGS[name](**fields)
        except (TypeError, ValueError) as exc:
            raise StudyError(f'{where}: settings.{name}: {exc}') from None
        out[name] = dict(fields)
    return out


def load_study(path: str | Path) -> Study:
    """Read a study spec (YAML) from ``path``; StudyError naming the file and the key."""
    import yaml
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise StudyError(f'study file {p}: cannot read it: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise StudyError(f'study file {p}: not valid YAML: {exc}') from None
    return study_from_mapping(doc, f'study file {p}', p.parent)


def draw_parameters(study: Study, index: int) -> tuple[tuple[str, float], ...]:
    """Sample ``index``'s perturbed values ((path, value), in ``perturb`` order): from
    ``default_rng([seed, index])``, so a function of (seed, index) only.
    """
    rng = np.random.default_rng([study.seed, int(index)])
    return tuple((p.path, p.draw(rng)) for p in study.perturb)


def perturbed_document(study: Study, params: Sequence[tuple[str, float]]) -> dict[str, Any]:
    """A copy of the nominal model document with ``params`` set at their paths."""
    doc = copy.deepcopy(dict(study.model))
    for path, value in params:
        container, key = walk(doc, path, study.where)
        container[key] = value
    return doc
