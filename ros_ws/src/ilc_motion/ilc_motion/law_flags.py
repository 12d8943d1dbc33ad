"""Command-line flags for the learner's parameters, generated from its ParamSpecs
(``ilc_controller.learner_params.PARAMETERS``: the one home of their names, defaults,
ranges and descriptions; importing it does not import rclpy).

Convention: parameter ``norm_optimal_error_weight`` is the flag
``--norm-optimal-error-weight`` ('_' → '-'); ``--law`` offers every law of
``ilc_controller.laws.LAWS``. A flag is the same as ``--set ilc_learner.<name>=VALUE``:
its value is read by :func:`parse_value`, and checked against the spec with the other
overrides. A per-joint value (``<joint>.<name>``) is set with ``--set`` only.

    parser = argparse.ArgumentParser()
    add_law_flags(parser)               # skips an option the parser already has
    args = parser.parse_args(argv)
    overrides = law_overrides(args)     # {parameter: value} of the flags given
"""
from __future__ import annotations

import argparse
from functools import partial
from typing import Any

from ilc_controller.learner_params import PARAMETERS
from ilc_motion_common.graph_guard import KEY_PARAM_SPEC

__all__ = ['add_law_flags', 'law_overrides', 'parse_value', 'flag_of', 'FLAG_PARAMETERS',
           'NOT_FLAGS']

#: Learner parameters without a flag: the shared quantities (``--set shared.<name>``),
#: the run's graph key and the learner's store (the orchestrator sets them: the store is
#: the run folder's ``learner/``, resumed by ``--resume RUN_DIR``).
NOT_FLAGS = frozenset({'joint_names', 'current_limit_a', KEY_PARAM_SPEC.name,
                       'storage_dir', 'resume'})
#: The ParamSpecs that get a flag, in declaration order.
FLAG_PARAMETERS = tuple(s for s in PARAMETERS if s.name not in NOT_FLAGS)
#: argparse ``dest`` of a generated flag: this prefix + the parameter name.
_DEST = 'ilc_learner.'


def parse_value(text: str, key: str = 'value') -> Any:
    """A ``--set`` or flag value, read as an experiment file's value is
    (:func:`ilc_motion.yaml_values.load_yaml`: YAML, and every number a user writes as a
    number, also those YAML 1.1 reads as text: ``1e-6``, ``2E3``); ArgumentTypeError
    naming ``key`` for NaN, ±inf or bad YAML.
    """
    from .yaml_values import NonFiniteNumber, load_yaml
    try:
        return load_yaml(text, key)
    except NonFiniteNumber:
        raise argparse.ArgumentTypeError(f'{key} = {text!r} is not a finite number (NaN and '
                                         'inf are refused)') from None
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'{key} = {text!r} is not a valid value: {exc}') \
            from None


def flag_of(name: str) -> str:
    """The flag of learner parameter ``name``: ``--`` + name with '_' as '-'."""
    return '--' + name.replace('_', '-')


_METAVAR = {bool: '{true,false}', int: 'INT', float: 'FLOAT', str: 'TEXT'}


def _kind(default: Any) -> str:
    return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}.get(
        type(default), type(default).__name__)


def _help(spec: Any) -> str:
    parts = [_kind(spec.default)]
    if spec.choices is not None:
        parts.append('one of ' + ', '.join(spec.choices))
    if spec.min_value is not None:
        parts.append(f'{spec.min_value:g} .. {spec.max_value:g}')
    parts.append(f'default {spec.default!r}')
    return f'{spec.description} [{"; ".join(parts)}]'.replace('%', '%%')


def add_law_flags(parser: argparse.ArgumentParser) -> list[str]:
    """Add a flag for each of :data:`FLAG_PARAMETERS` (in a group "ilc_learner
    parameters"); an option the parser already defines is skipped. Returns the
    parameters given a flag.
    """
    group = parser.add_argument_group(
        'ilc_learner parameters',
        'One flag per learner parameter (its ParamSpec): --NAME-WITH-DASHES VALUE is\n'
        '--set ilc_learner.name_with_underscores=VALUE (numbers as 1e-6, 2E3 or .5).\n'
        "Not given: the experiment file's value, else the node's default (shown).")
    added = []
    for spec in FLAG_PARAMETERS:
        flag = flag_of(spec.name)
        if flag in parser._option_string_actions:
            continue
        group.add_argument(flag, dest=_DEST + spec.name, default=None,
                           metavar=None if spec.choices is not None else _METAVAR.get(
                               type(spec.default), 'VALUE'),
                           choices=spec.choices,
                           type=partial(parse_value, key=flag),
                           help=_help(spec))
        added.append(spec.name)
    return added


def law_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """``{parameter: value}`` of the generated flags given on the command line."""
    return {dest[len(_DEST):]: value for dest, value in vars(args).items()
            if dest.startswith(_DEST) and value is not None}
