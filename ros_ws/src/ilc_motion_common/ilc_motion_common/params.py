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
- ``joint_names`` (:data:`JOINT_NAMES_SPEC`) is a non-empty list of distinct names,

Several joints: a spec with ``per_joint=True`` may be set for one joint as
``<joint>.<name>`` (in a params file ``<joint>: {<name>: value}``, as ros2_control's
``gains.<joint>.p``); the plain ``<name>`` is every joint's default.
:func:`joint_values` gives one joint's values.

and raises one :class:`ParameterError` listing every problem. The node's ``main()``
logs the message and exits with code 1 (see :func:`exit_on_parameter_error`).

The spec is plain data (no rclpy import at module level), so tests can compare it
with the YAML files in ``config/`` without a ROS graph.
"""
from __future__ import annotations

from dataclasses import dataclass
import re
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

from .topics import SLIDER_JOINT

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
    """One parameter: name, default value (its type is the parameter's type; an
    empty list ``[]`` takes a list of numbers, read as doubles, and an empty YAML list,
    which rcl passes as a value not set), description with units,
    optional inclusive range [min_value, max_value], allowed strings, and whether it
    may change at run time.
    """

    name: str
    default: ParamValue
    description: str
    min_value: float | int | None = None
    max_value: float | int | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True
    per_joint: bool = False   # may also be set per joint, as '<joint>.<name>'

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


#: The joints a node handles, in order; the reference's ``joint_names`` must be the
#: same list. One joint, the paper's slider, by default.
JOINT_NAMES_SPEC = ParamSpec('joint_names', [SLIDER_JOINT],
                             "joints in order (the reference's joint_names); per-joint "
                             'parameters are set as <joint>.<name>')

_JOINT_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')


def joint_names_problems(names: Any) -> list[str]:
    """Why ``names`` cannot be a ``joint_names`` value (empty = fine): a non-empty
    list of distinct names of letters, digits and '_' (a parameter name's token).
    """
    if not isinstance(names, (list, tuple)) or not names:
        return [f'joint_names = {names!r}: give a non-empty list of joint names']
    bad = [n for n in names if not isinstance(n, str) or not _JOINT_NAME.match(n)]
    if bad:
        return [f'joint_names = {list(names)!r}: {bad!r} not a name of letters, digits '
                "and '_' starting with a letter"]
    if len(set(names)) != len(names):
        return [f'joint_names = {list(names)!r}: a joint is named twice']
    return []


def joint_values(values: Mapping[str, ParamValue], joint: str) -> dict[str, ParamValue]:
    """One joint's parameter values from :func:`declare_parameters`' result: every
    plain ``<name>``, replaced by ``<joint>.<name>`` where that is declared.
    """
    return {name: values.get(f'{joint}.{name}', value)
            for name, value in values.items() if '.' not in name}


def _type_name(value: Any) -> str:
    return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}.get(
        type(value), type(value).__name__)


def declare_parameters(node: 'Node', specs: Iterable[ParamSpec]) -> dict[str, ParamValue]:
    """Declare every spec on ``node`` and return ``{name: value}`` (overrides applied).

    Raises:
        ParameterError: listing every out-of-range, wrongly typed, not-allowed or
            unknown parameter (all of them, not only the first).
    """
    specs = list(specs)
    problems: list[str] = []
    values: dict[str, ParamValue] = {}
    overrides = getattr(node, '_parameter_overrides', {})
    for spec in specs:
        _declare_one(node, spec.name, spec.default, spec, overrides, values, problems)
    declared = {spec.name for spec in specs}
    joints = values.get(JOINT_NAMES_SPEC.name)
    if joints is not None:
        joint_problems = joint_names_problems(joints)
        problems += joint_problems
        per_joint = [s for s in specs if s.per_joint and s.name in values]
        for joint in (joints if not joint_problems else ()):
            for spec in per_joint:
                name = f'{joint}.{spec.name}'
                declared.add(name)
                _declare_one(node, name, values[spec.name], spec, overrides, values,
                             problems)
    unknown = sorted(name for name in overrides
                     if name not in declared and not node.has_parameter(name)
                     and name not in BUILTIN_PARAMETERS)
    if unknown:
        problems.append('unknown parameter(s): ' + ', '.join(unknown)
                        + '; known: ' + ', '.join(sorted(declared)))
    if problems:
        raise ParameterError(problems, node.get_fully_qualified_name())
    return values


def _declare_one(node: 'Node', name: str, default: ParamValue, spec: ParamSpec,
                 overrides: Mapping[str, Any], values: dict[str, ParamValue],
                 problems: list[str]) -> None:
    """Declare ``name`` (``spec``'s type, range and choices, ``default``); store its
    value in ``values`` or one line in ``problems``.
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    given = overrides[name].value if name in overrides else default
    try:
        if isinstance(spec.default, list) and not spec.default:
            # An empty list default is a double array (rclpy would type [] as bytes);
            # integers are accepted as doubles, as for a double parameter.
            if given is None:   # rcl reads an empty YAML list ('[]') as a value not set
                given = []
            if not isinstance(given, (list, tuple)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in given):
                problems.append(f'{name} = {given!r} has type {_type_name(given)}, expected '
                                'a list of numbers (e.g. [0.0, 0.5])')
                return
            # (empty, rclpy types the value as a byte array: still a set, empty list)
            param = node.declare_parameter(name, [float(v) for v in given], spec.descriptor(),
                                           ignore_override=True)
            values[name] = list(param.value)
            return
        if (isinstance(spec.default, float) and isinstance(given, int)
                and not isinstance(given, bool)):
            # '-p mass_kg:=1' is an integer for rcl; accept it for a double parameter.
            param = node.declare_parameter(name, float(given), spec.descriptor(),
                                           ignore_override=True)
        else:
            param = node.declare_parameter(name, default, spec.descriptor())
    except InvalidParameterValueException:
        problems.append(f'{name} = {given!r} is out of range '
                        f'[{spec.min_value}, {spec.max_value}]: {spec.description}')
        return
    except InvalidParameterTypeException:
        problems.append(f'{name} = {given!r} has type {_type_name(given)}, expected '
                        f'{_type_name(spec.default)} (e.g. {spec.default!r})')
        return
    value = param.value
    if spec.choices is not None and value not in spec.choices:
        problems.append(f'{name} = {value!r} is not one of {", ".join(spec.choices)}')
        return
    values[name] = value


def spec_defaults(specs: Iterable[ParamSpec]) -> dict[str, ParamValue]:
    """``{name: default}`` of a spec (what the package's config YAML must hold)."""
    return {spec.name: spec.default for spec in specs}


def flat_parameters(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """``{'gantry_x': {'mass_kg': 1.2}}`` as rcl reads it from a params file:
    ``{'gantry_x.mass_kg': 1.2}`` (nested mappings joined with '.').
    """
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flat_parameters(value, name + '.'))
        else:
            out[name] = value
    return out


def value_problems(specs: Iterable[ParamSpec], values: Mapping[str, Any],
                   joint_names: Sequence[str] | None = None) -> list[str]:
    """What :func:`declare_parameters` would refuse in ``values`` (``{name: value}``,
    nested mappings read as ``<joint>.<name>``), checked without a node (an experiment
    file before anything starts): unknown names (with the closest known one), wrong
    types, values out of range or not allowed, a per-joint value for a joint not in
    ``joint_names`` (``values``' own, else the argument, else the spec's default).
    One line per problem, each starting with the parameter's name; empty = fine.
    """
    import difflib
    by_name = {spec.name: spec for spec in specs}
    values = flat_parameters(values)
    if JOINT_NAMES_SPEC.name in values:
        joint_names = values[JOINT_NAMES_SPEC.name]
    elif joint_names is None and JOINT_NAMES_SPEC.name in by_name:
        joint_names = by_name[JOINT_NAMES_SPEC.name].default  # type: ignore[assignment]
    problems: list[str] = []
    for name, given in values.items():
        joint, _, plain = name.rpartition('.')
        spec = by_name.get(plain if joint else name)
        if spec is None:
            if name not in BUILTIN_PARAMETERS:
                close = difflib.get_close_matches(plain, sorted(by_name), n=1) or sorted(
                    known for known in by_name if known.startswith(plain))[:1]
                problems.append(f'{name}: unknown parameter'
                                + (f' (did you mean {close[0]}?)' if close else ''))
            continue
        if joint and not spec.per_joint:
            problems.append(f'{name}: {plain} is not set per joint (set {plain} itself)')
            continue
        if joint and (not isinstance(joint_names, (list, tuple)) or joint not in joint_names):
            problems.append(f'{name}: {joint!r} is not in joint_names {joint_names!r}')
            continue
        if spec.name == JOINT_NAMES_SPEC.name:
            problems += joint_names_problems(given)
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
