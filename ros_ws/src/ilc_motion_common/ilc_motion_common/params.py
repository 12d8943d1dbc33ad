"""Declare node parameters from a spec, and refuse bad configurations clearly.

A node lists its parameters as :class:`ParamSpec` entries (name, default,
description, range, read-only, allowed strings). :func:`declare_parameters`
declares them all, then checks

- every value is in range (rclpy rejects out-of-range values at declaration;
  the rejection is turned into one readable line per parameter),
- every value has the declared type (e.g. ``mass_kg: 1`` instead of ``1.0``),
- string parameters with ``choices`` hold one of them,
- no parameter override (``--params-file`` / ``-p``) names an undeclared parameter
  (rclpy silently ignores those; a typo would otherwise go unnoticed),

and raises one :class:`ParameterError` listing every problem. The node's ``main()``
logs the message and exits with code 1 (see :func:`exit_on_parameter_error`).

The spec is plain data (no rclpy import at module level), so tests can compare it
with the YAML files in ``config/`` without a ROS graph.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from rclpy.node import Node

#: Parameters rclpy declares by itself on every node.
BUILTIN_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

ParamValue = bool | int | float | str | list


class ParameterError(ValueError):
    """A node's configuration is unusable: unknown names, bad values or types.

    Attributes:
        problems: one human-readable line per offending parameter.
        node_name: fully qualified name of the node (or '' when unknown).
    """

    def __init__(self, problems: Sequence[str], node_name: str = '') -> None:
        self.problems = list(problems)
        self.node_name = node_name
        where = f' of node {node_name}' if node_name else ''
        super().__init__(f'invalid parameters{where}:\n  - ' + '\n  - '.join(self.problems))


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default value (its type is the parameter's type),
    description with units, optional inclusive range [min_value, max_value],
    allowed strings, and whether it may change at run time.
    """

    name: str
    default: ParamValue
    description: str
    min_value: float | int | None = None
    max_value: float | int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    def __post_init__(self) -> None:
        if (self.min_value is None) != (self.max_value is None):
            raise ValueError(f'{self.name}: give both min_value and max_value, or neither')
        if self.min_value is not None and isinstance(self.default, bool):
            raise ValueError(f'{self.name}: a bool parameter has no range')
        if self.choices is not None and self.default not in self.choices:
            raise ValueError(f'{self.name}: default {self.default!r} not in {self.choices}')
        if self.min_value is not None and not (self.min_value <= self.default <= self.max_value):
            raise ValueError(f'{self.name}: default {self.default!r} outside '
                             f'[{self.min_value}, {self.max_value}]')

    def descriptor(self):
        """The rcl_interfaces ParameterDescriptor of this spec."""
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                        ParameterDescriptor)
        desc = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.min_value is not None:
            if isinstance(self.default, int):
                desc.integer_range = [IntegerRange(from_value=int(self.min_value),
                                                   to_value=int(self.max_value), step=0)]
            else:
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(self.min_value), to_value=float(self.max_value), step=0.0)]
            desc.additional_constraints = f'{self.min_value} <= value <= {self.max_value}'
        if self.choices is not None:
            desc.additional_constraints = 'one of: ' + ', '.join(self.choices)
        return desc


def _type_name(value: Any) -> str:
    return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}.get(
        type(value), type(value).__name__)


def declare_parameters(node: 'Node', specs: Iterable[ParamSpec]) -> dict[str, ParamValue]:
    """Declare every spec on ``node`` and return ``{name: value}`` (overrides applied).

    Raises:
        ParameterError: listing every out-of-range, wrongly typed, not-allowed or
            unknown parameter (all of them, not only the first).
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    specs = list(specs)
    problems: list[str] = []
    values: dict[str, ParamValue] = {}
    overrides = getattr(node, '_parameter_overrides', {})
    for spec in specs:
        given = overrides[spec.name].value if spec.name in overrides else spec.default
        try:
            if (isinstance(spec.default, float) and isinstance(given, int)
                    and not isinstance(given, bool)):
                # '-p mass_kg:=1' is an integer for rcl; accept it for a double parameter.
                param = node.declare_parameter(spec.name, float(given), spec.descriptor(),
                                               ignore_override=True)
            else:
                param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except InvalidParameterValueException:
            problems.append(f'{spec.name} = {given!r} is out of range '
                            f'[{spec.min_value}, {spec.max_value}]: {spec.description}')
            continue
        except InvalidParameterTypeException:
            problems.append(f'{spec.name} = {given!r} has type {_type_name(given)}, expected '
                            f'{_type_name(spec.default)} (e.g. {spec.default!r})')
            continue
        value = param.value
        if spec.choices is not None and value not in spec.choices:
            problems.append(f'{spec.name} = {value!r} is not one of {", ".join(spec.choices)}')
            continue
        values[spec.name] = value
    declared = {spec.name for spec in specs}
    unknown = sorted(name for name in overrides
                     if name not in declared and not node.has_parameter(name)
                     and name not in BUILTIN_PARAMETERS)
    if unknown:
        problems.append('unknown parameter(s): ' + ', '.join(unknown)
                        + '; known: ' + ', '.join(sorted(declared)))
    if problems:
        raise ParameterError(problems, node.get_fully_qualified_name())
    return values


def spec_defaults(specs: Iterable[ParamSpec]) -> dict[str, ParamValue]:
    """``{name: default}`` of a spec (what the package's config YAML must hold)."""
    return {spec.name: spec.default for spec in specs}


def value_problems(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> list[str]:
    """What :func:`declare_parameters` would refuse in ``values`` (``{name: value}``),
    checked without a node (an experiment file before anything starts): unknown names
    (with the closest known one), wrong types, values out of range or not allowed.
    One line per problem, each starting with the parameter's name; empty = fine.
    """
    import difflib
    by_name = {spec.name: spec for spec in specs}
    problems: list[str] = []
    for name, given in values.items():
        spec = by_name.get(name)
        if spec is None:
            if name not in BUILTIN_PARAMETERS:
                close = difflib.get_close_matches(name, sorted(by_name), n=1)
                problems.append(f'{name}: unknown parameter'
                                + (f' (did you mean {close[0]}?)' if close else ''))
            continue
        want = spec.default
        int_for_double = (isinstance(want, float) and isinstance(given, int)
                          and not isinstance(given, bool))
        if type(given) is not type(want) and not int_for_double:
            problems.append(f'{name} = {given!r} has type {_type_name(given)}, expected '
                            f'{_type_name(want)} (e.g. {want!r})')
        elif spec.min_value is not None and not spec.min_value <= given <= spec.max_value:
            problems.append(f'{name} = {given!r} is out of range '
                            f'[{spec.min_value}, {spec.max_value}]: {spec.description}')
        elif spec.choices is not None and given not in spec.choices:
            problems.append(f'{name} = {given!r} is not one of {", ".join(spec.choices)}')
    return problems


def exit_on_parameter_error(exc: ParameterError, fallback_logger: str) -> int:
    """Log ``exc`` as an error through rclpy's logging and return the exit code 1."""
    import rclpy.logging
    name = exc.node_name.lstrip('/').replace('/', '.') or fallback_logger
    rclpy.logging.get_logger(name).error(str(exc))
    return 1


def params_file_problems(argv: Sequence[str]) -> list[str]:
    """Readable problems with the ``--params-file`` files named in ``argv``: missing
    or unreadable files, YAML syntax errors (with line and column), and a structure
    rcl refuses (the file must map node names, optionally nested in namespaces, to
    ``{ros__parameters: {name: value}}``). Empty when every file looks fine.
    """
    import yaml
    problems: list[str] = []
    paths = [argv[i + 1] for i, arg in enumerate(argv[:-1]) if arg == '--params-file']
    for path in paths:
        try:
            with open(path, encoding='utf-8') as fh:
                text = fh.read()
        except OSError as exc:
            problems.append(f'params file {path}: cannot read it: {exc.strerror}')
            continue
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
            what = getattr(exc, 'problem', None) or str(exc).splitlines()[0]
            problems.append(f'params file {path}: not valid YAML{where}: {what}')
            continue
        problems += [f'params file {path}: {p}' for p in _structure_problems(doc)]
    return problems


def _structure_problems(doc: Any, where: str = '') -> list[str]:
    if doc is None and not where:
        return ['the file is empty']
    if not isinstance(doc, dict):
        return [f'{where or "the top level"} must be a mapping of node names to '
                '{ros__parameters: {...}}, got ' + type(doc).__name__]
    if 'ros__parameters' in doc:
        params = doc['ros__parameters']
        out = [] if isinstance(params, dict) else [
            f'{where}/ros__parameters must be a mapping of parameter names to values']
        others = sorted(str(k) for k in doc if k != 'ros__parameters')
        if others:
            out.append(f'{where}: keys {others} next to ros__parameters are not allowed')
        return out
    out: list[str] = []
    for key, value in doc.items():
        path = f'{where}/{key}'
        if not isinstance(value, dict):
            out.append(f'{path!r} holds a value but no ros__parameters section: parameters '
                       "go in a 'ros__parameters:' mapping under the node name "
                       "(pd_controller: {ros__parameters: {kp_a_per_m: 207.8}})")
        else:
            out += _structure_problems(value, path)
    return out


def init_or_exit(args: Sequence[str] | None, node_name: str) -> bool:
    """``rclpy.init(args=args)``; when rcl refuses the command line (typically a
    malformed ``--params-file``) write one clear error line per problem to stderr and
    return True: the caller exits with code 1 (no traceback).
    """
    import sys

    import rclpy
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rclpy's RCLError: rcl could not parse the arguments
        argv = list(args) if args is not None else list(sys.argv)
        problems = params_file_problems(argv)
        rcl_text = ' '.join(str(exc).split())
        # rcl appends ", at /path/file.c:123" source locations: drop them.
        import re
        rcl_text = re.sub(r',? at [^ ,]+\.c:\d+', '', rcl_text)
        lines = problems or [f'rcl refused the command line: {rcl_text}']
        sys.stderr.write(f'[ERROR] [{node_name}]: cannot start, invalid configuration:\n'
                         + ''.join(f'  - {line}\n' for line in lines)
                         + (f'  (rcl: {rcl_text})\n' if problems else ''))
        sys.stderr.flush()
        return True
    return False
