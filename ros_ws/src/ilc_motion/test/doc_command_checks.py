"""The checks of one command the docs show (doc_commands: the rule): the tool exists,
its parser takes the arguments, the parameters are declared, the files exist.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import inspect
import io
import os
import re
import shlex
import sys
from pathlib import Path
from types import ModuleType
from typing import Any, Callable
from unittest import mock

ROOT = Path(__file__).resolve().parents[4]
#: options whose value is a file or folder the command writes (need not exist)
OUTPUT_OPTIONS = frozenset({'--out', '--json', '--plot', '--run-dir', '--work',
                            'storage_dir'})
_FILE_SUFFIX = re.compile(r'\.(ya?ml|csv|npz|npy|json|png|mcap|pkl|pickle|txt|md|py|sh|xml)$')


def is_placeholder(word: str) -> bool:
    """A word the user replaces: ``<...>``, ``...``, or a part in CAPITALS."""
    if any(c in word for c in '<‹') or '...' in word or '…' in word:
        return True
    return any(re.fullmatch(r'[A-Z][A-Z0-9]*', part) for part in re.split(r'[/._:\-=+]', word))


# ---- the tools ----

class _Stop(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__('parser')
        self.parser = parser


def tool_parser(main: Callable[..., Any]) -> argparse.ArgumentParser:
    """The parser ``main`` builds: ``main`` runs until its ``parse_args``, which raises."""
    def stop(self: argparse.ArgumentParser, *_: Any, **__: Any) -> None:
        raise _Stop(self)
    takes_argv = bool(inspect.signature(main).parameters)
    with mock.patch.object(argparse.ArgumentParser, 'parse_args', stop), \
            mock.patch.object(sys, 'argv', ['tool']):
        try:
            main([]) if takes_argv else main()
        except _Stop as found:
            return found.parser
    raise AssertionError(f'{main.__module__}.main parsed no arguments')


_MODULES: dict[Path, ModuleType] = {}


def script_module(path: Path) -> ModuleType:
    """The module of script ``path`` (a wrapper's import of its tool included), its
    folder on ``sys.path`` as ``python path`` puts it (benchmarks/ imports its siblings).
    """
    if path not in _MODULES:
        if str(path.parent) not in sys.path:
            sys.path.append(str(path.parent))
        name = 'doc_tool_' + re.sub(r'\W', '_', str(path.relative_to(ROOT)))
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _MODULES[path] = module
    return _MODULES[path]


def console_script(package: str, executable: str) -> str | None:
    """``module`` of ``executable = module:main`` in the package's setup.py, else None."""
    setup = ROOT / 'ros_ws' / 'src' / package / 'setup.py'
    if not setup.is_file():
        return None
    m = re.search(rf"'{re.escape(executable)} = ([\w.]+):main'", setup.read_text('utf-8'))
    return m.group(1) if m else None


def _typed(parser: argparse.ArgumentParser, args: list[str]) -> list[str]:
    """``args`` with a placeholder value of an int / float option made a number."""
    out = list(args)
    for i, word in enumerate(out[1:], 1):
        action = parser._option_string_actions.get(out[i - 1])
        if action is not None and is_placeholder(word) and action.type in (int, float):
            out[i] = '1'
    return out


def _no_abbreviations(parser: argparse.ArgumentParser) -> None:
    """A doc writes every option in full: ``--pd-onl`` is refused (sub-commands too)."""
    parser.allow_abbrev = False
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _no_abbreviations(sub)


def _positional_paths(parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                      earlier: str) -> list[str]:
    """The positional file arguments (argparse ``type=Path``) that name nothing."""
    words = []
    for action in parser._actions:
        value = getattr(namespace, action.dest, None)
        if not action.option_strings and action.type is Path and value is not None:
            words += [str(v) for v in (value if isinstance(value, list) else [value])]
    return path_problems(words, earlier, every_word=True)


def parse_problems(main: Callable[..., Any], args: list[str], earlier: str = '') -> list[str]:
    """What the tool's parser (and its own checks after parsing) refuses in ``args``;
    ``earlier``: the lines before it in its block (the files they made).
    """
    parser = tool_parser(main)
    _no_abbreviations(parser)
    elided = [i for i, word in enumerate(args) if word in ('...', '…')]   # "and more"
    args = [w for i, w in enumerate(args) if i not in elided
            and not (i + 1 in elided and w.startswith('-'))]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            namespace = parser.parse_args(_typed(parser, args))
    except SystemExit as stop:
        lines = err.getvalue().strip().splitlines()
        return [] if stop.code == 0 else [lines[-1] if lines else f'exit {stop.code}']
    module = sys.modules.get(main.__module__)
    problems = _positional_paths(parser, namespace, earlier)
    laws = getattr(namespace, 'laws', None)
    if isinstance(laws, str):
        from ilc_controller.laws import LAWS
        problems += [f'--laws: {law!r} is no law' for law in laws.split(',') if law not in LAWS]
    check = getattr(module, 'experiment_config', None)   # run_experiment's own checks
    if check is not None:
        try:
            check(namespace)
        except Exception as exc:   # noqa: BLE001 (ExperimentError, OSError, YAML, ...)
            problems.append(f'{type(exc).__name__}: {exc}')
    return problems


def ros_args_problems(executable: str, args: list[str]) -> list[str]:
    """``-p NAME:=VALUE`` of ``--ros-args`` against the node's ParamSpecs."""
    import yaml
    from ilc_motion.param_reference import NODES
    from ilc_motion_common.params import value_problems
    modules = {node: module for node, _, module in NODES}
    values = {}
    for i, word in enumerate(args):
        if word == '-p' and i + 1 < len(args):
            name, _, value = args[i + 1].partition(':=')
            values[name] = yaml.safe_load(value)
    if not values:
        return []
    if executable not in modules:
        return [f'{executable}: no ParamSpecs to check -p against']
    return value_problems(importlib.import_module(modules[executable]).PARAMETERS, values)


def make_targets() -> dict[str, str | None]:
    """Makefile target -> the script its recipe runs with ``$(ARGS)`` (None: no script)."""
    text = (ROOT / 'Makefile').read_text(encoding='utf-8')
    out: dict[str, str | None] = {}
    for m in re.finditer(r'^([\w.-]+):(?!=)[^\n]*\n((?:\t[^\n]*\n?)*)', text, re.M):
        script = re.search(r'python (\S+\.py) \$\(ARGS\)', m.group(2))
        out.setdefault(m.group(1), script.group(1) if script else None)
        if script:
            out[m.group(1)] = script.group(1)
    return out


def make_variables() -> set[str]:
    text = (ROOT / 'Makefile').read_text(encoding='utf-8')
    return set(re.findall(r'^(\w+) *[?:]?=', text, re.M))


# ---- the checks ----

def _looks_like_path(word: str) -> bool:
    return ('/' in word or bool(_FILE_SUFFIX.search(word))) and not word.startswith('-')


def path_problems(args: list[str], earlier: str, every_word: bool = False) -> list[str]:
    """The file words of ``args`` (``every_word``: all of them) that name nothing (the
    rule for paths of doc_commands).
    """
    out = []
    for i, word in enumerate(args):
        option, value = (args[i - 1] if i else ''), word
        if ':=' in word:
            option, _, value = word.partition(':=')
        elif word.startswith('--') and '=' in word:
            option, _, value = word.partition('=')
        if option in OUTPUT_OPTIONS or value.startswith('/') or not (
                every_word or _looks_like_path(value)):
            continue
        if (ROOT / value).exists() or (ROOT / 'ros_ws' / value).exists() \
                or is_placeholder(value) or value.startswith('runs/') or value in earlier:
            continue
        out.append(f'{value}: no such file in the repository (a placeholder is written in '
                   'CAPITALS or <angle brackets>)')
    return out


def _script(words: list[str], earlier: str, direct: bool, inline: bool = False) -> list[str]:
    """``SCRIPT ARGS...`` (``python SCRIPT`` or, ``direct``, the script called itself)."""
    path = ROOT / words[0]
    if not path.is_file():
        return [f'{words[0]}: no such script']
    if direct and not os.access(path, os.X_OK):
        return [f'{words[0]}: not executable (call it as scripts/ros_env.sh python {words[0]})']
    problems = path_problems(words[1:], earlier)
    if path.suffix == '.py' and (len(words) > 1 or not inline):
        main = getattr(script_module(path), 'main', None)
        if main is None:
            return problems + [f'{words[0]}: no main()']
        problems += parse_problems(main, words[1:], earlier)
    return problems


def _python(words: list[str], earlier: str, inline: bool) -> list[str]:
    if len(words) < 2:
        return []
    if words[1] == '-c':
        try:
            compile(words[2], '<python -c>', 'exec')
        except SyntaxError as exc:
            return [f'python -c: {exc}']
        return []
    if words[1] == '-m':
        found = importlib.util.find_spec(words[2].split()[0])
        return [] if found else [f'python -m {words[2]}: no such module']
    return _script(words[1:], earlier, False, inline)


def _make(words: list[str], earlier: str) -> list[str]:
    targets, variables = make_targets(), make_variables()
    goals = [w for w in words if '=' not in w and not w.startswith('-')]
    problems = [f'make {g}: no such target in the Makefile' for g in goals if g not in targets]
    for word in words:
        name, eq, value = word.partition('=')
        if not eq:
            continue
        if name not in variables:
            problems.append(f'make {name}=: no such variable in the Makefile')
        elif name == 'ARGS':
            for goal in goals:
                script = targets.get(goal)
                if script is not None:
                    problems += _script([script, *shlex.split(value)], earlier, False)
    return problems


def _ros2_run(words: list[str], earlier: str, inline: bool) -> list[str]:
    if len(words) < 4 or is_placeholder(words[3]):
        return []
    package, executable, rest = words[2], words[3], words[4:]
    if not (ROOT / 'ros_ws' / 'src' / package).is_dir():
        return []   # not a package of this repository
    if not (ROOT / 'ros_ws' / 'install' / package / 'lib' / package / executable).exists():
        return [f'ros2 run {package} {executable}: no such installed executable']
    cut = rest.index('--ros-args') if '--ros-args' in rest else len(rest)
    tool_args, ros_args = rest[:cut], rest[cut + 1:]
    problems = path_problems(rest, earlier)
    module = console_script(package, executable)
    if package == 'ilc_motion' and module is not None and (rest or not inline):
        problems += parse_problems(importlib.import_module(module).main, tool_args, earlier)
    return problems + ros_args_problems(executable, ros_args)


def _colcon(words: list[str]) -> list[str]:
    from colcon_core.verb import get_verb_extensions
    verbs = get_verb_extensions()
    return [] if len(words) < 2 or words[1] in verbs else [f'colcon {words[1]}: no such verb']


def word_problems(words: list[str], earlier: str = '', inline: bool = False) -> list[str]:
    """What is wrong with one simple command (its words), by the module's rule; ``inline``:
    a tool named without arguments in prose is a mention (only its existence is checked).
    """
    if words[0] == 'scripts/ros_env.sh':
        words = words[1:]
    if words[:2] == ['nice', '-n']:
        words = words[3:]
    if not words:
        return []
    first = words[0]
    if first == 'make':
        return _make(words[1:], earlier)
    if first in ('python', 'python3'):
        return _python(words, earlier, inline)
    if first.startswith(('scripts/', 'benchmarks/')):
        return _script(words, earlier, True, inline)
    if first == 'ros2' and words[1:2] == ['run']:
        return _ros2_run(words, earlier, inline)
    if first == 'colcon':
        return _colcon(words)
    if first == 'bash' and len(words) > 1:
        return path_problems(words[1:2], earlier)
    return []
