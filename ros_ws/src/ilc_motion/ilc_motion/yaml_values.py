"""How a user's YAML value is read, in an experiment file and in ``--set`` alike: YAML
(``true`` a bool, ``1`` an int, text a string) with every number a user writes read as a
float, also those YAML 1.1 reads as text (``1e-6``, ``2E3``, ``-5e+3``); NaN and ±inf
(``.nan``, ``nan``, ``inf``, ``-.inf``) are refused, naming the line and column.

    load_yaml(path.read_text(), str(path))    # ValueError: "F, line 3, column 18: ..."
"""
from __future__ import annotations

import math
import re
from typing import Any

import yaml

__all__ = ['NumberLoader', 'load_yaml', 'NonFiniteNumber']

#: Numbers YAML 1.1 leaves as text: an exponent without a dot or a signed exponent
#: (1e-6, 2E3, 5e+3), and NaN / infinity spelt as Python spells them (nan, inf).
_MORE_FLOATS = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+
                              |[-+]?(?:nan|NaN|NAN|inf|Inf|INF|infinity|Infinity))$""", re.X)


class _NonFinite(yaml.constructor.ConstructorError):
    """A NaN or ±inf value (its ``problem_mark`` is where it is)."""


class NonFiniteNumber(ValueError):
    """What :func:`load_yaml` raises for a NaN or ±inf value."""


class NumberLoader(yaml.SafeLoader):
    """yaml.SafeLoader reading :data:`_MORE_FLOATS` as floats and refusing non-finite
    floats.
    """


NumberLoader.yaml_implicit_resolvers = {
    first: list(resolvers) for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
NumberLoader.add_implicit_resolver('tag:yaml.org,2002:float', _MORE_FLOATS,
                                   list('-+0123456789.nNiI'))


def _finite_float(loader: NumberLoader, node: yaml.ScalarNode) -> float:
    value = loader.construct_yaml_float(node)   # also 1e-6, nan: float() reads them
    if not math.isfinite(value):
        raise _NonFinite(None, None, f'{node.value!r} is not a finite number (NaN and inf '
                             'are refused)', node.start_mark)
    return value


NumberLoader.add_constructor('tag:yaml.org,2002:float', _finite_float)


def load_yaml(text: str, where: str = '<text>') -> Any:
    """The YAML document ``text`` read by :class:`NumberLoader`. ValueError naming
    ``where``, the line and the column of a syntax error, NonFiniteNumber (a ValueError)
    of a non-finite number.
    """
    try:
        return yaml.load(text, Loader=NumberLoader)  # noqa: S506 - a SafeLoader
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        at = f', line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
        error = NonFiniteNumber if isinstance(exc, _NonFinite) else ValueError
        raise error(f'{where}{at}: {exc.problem}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{where}: {exc}') from None
