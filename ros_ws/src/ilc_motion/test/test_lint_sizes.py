"""One job per module: no package module over 400 lines, no function over 60.

Counted over every module of ``ros_ws/src/<package>/<package>/`` (tests and setup.py
are not); a function's length is ``end_lineno - lineno + 1`` of its ast node (the
decorators not counted, the docstring counted). The allowlists below name what is
kept longer on purpose, each with its reason; an entry that is no longer needed fails
too, so the lists only shrink.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / 'ros_ws' / 'src'
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60

#: Modules (path from ros_ws/src) kept over MAX_MODULE_LINES, with the reason.
MODULE_ALLOWLIST: dict[str, str] = {}

#: Functions (``path:qualified.name``) kept over MAX_FUNCTION_LINES, with the reason.
FUNCTION_ALLOWLIST: dict[str, str] = {
    'ilc_controller/ilc_controller/convergence.py:analyze_convergence':
        'one sequence (circles, lifted map, verdict, prediction, report) of 64 lines; a '
        'helper for its messages pushes convergence.py (400 lines) over 400',
    'ilc_motion/ilc_motion/synthetic.py:write_trial_bag':
        'a 25-line docstring for its 14 arguments and a 45-line body of one sequence (the '
        'messages of a bag in time order); a further split needs a helper of 16 arguments',
}


def package_modules() -> list[Path]:
    """Every module of the packages' import trees (not tests, not setup.py)."""
    out = []
    for init in sorted(SRC.glob('*/*/__init__.py')):
        package = init.parent
        if package.name != package.parent.name:   # ros_ws/src/<pkg>/<pkg>/ only
            continue
        out += [p for p in sorted(package.rglob('*.py'))
                if 'test' not in p.relative_to(package).parts[:-1]]
    return out


def _functions(tree: ast.AST) -> list[tuple[str, ast.AST]]:
    """(qualified name, node) of every function and method, nested ones included."""
    found: list[tuple[str, ast.AST]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                found.append((prefix + child.name, child))
                visit(child, f'{prefix}{child.name}.')
            elif isinstance(child, ast.ClassDef):
                visit(child, f'{prefix}{child.name}.')
            else:
                visit(child, prefix)
    visit(tree, '')
    return found


def too_long(paths: list[Path], root: Path = SRC) -> tuple[dict[str, int], dict[str, int]]:
    """Modules over MAX_MODULE_LINES and functions over MAX_FUNCTION_LINES: {name: lines}."""
    modules: dict[str, int] = {}
    functions: dict[str, int] = {}
    for path in paths:
        rel = path.relative_to(root).as_posix()
        text = path.read_text()
        if (n := len(text.splitlines())) > MAX_MODULE_LINES:
            modules[rel] = n
        for name, node in _functions(ast.parse(text, str(path))):
            length = node.end_lineno - node.lineno + 1  # type: ignore[attr-defined]
            if length > MAX_FUNCTION_LINES:
                functions[f'{rel}:{name}'] = length
    return modules, functions


def test_the_scan_finds_the_package_modules() -> None:
    paths = {p.relative_to(SRC).as_posix() for p in package_modules()}
    assert 'ilc_motion/ilc_motion/orchestrator.py' in paths
    assert 'ilc_model/ilc_model/simulation.py' in paths
    assert not any('/test/' in p or p.endswith('/setup.py') for p in paths)


def test_no_module_over_400_lines() -> None:
    modules, _ = too_long(package_modules())
    over = {name: n for name, n in modules.items() if name not in MODULE_ALLOWLIST}
    assert not over, f'modules over {MAX_MODULE_LINES} lines (split them by job): {over}'


def test_no_function_over_60_lines() -> None:
    _, functions = too_long(package_modules())
    over = {name: n for name, n in functions.items() if name not in FUNCTION_ALLOWLIST}
    assert not over, f'functions over {MAX_FUNCTION_LINES} lines (split them): {over}'


def test_the_allowlists_hold_only_what_is_still_needed() -> None:
    modules, functions = too_long(package_modules())
    stale = [name for name in MODULE_ALLOWLIST if name not in modules]
    stale += [name for name in FUNCTION_ALLOWLIST if name not in functions]
    assert not stale, f'allowlisted but no longer too long (remove the entry): {stale}'
    assert all(why.strip() for why in {**MODULE_ALLOWLIST, **FUNCTION_ALLOWLIST}.values())


def test_the_counts_catch_a_long_function_and_module(tmp_path: Path) -> None:
    """The counter itself: a 61-line method and a 401-line module are found, a 60-line
    function and a 400-line module are not.
    """
    body = '\n'.join(f'        x{i} = {i}' for i in range(60))
    (tmp_path / 'long.py').write_text(f'class C:\n    def f(self):\n{body}\n' + '\n' * 339)
    short = '\n'.join(f'    x{i} = {i}' for i in range(59))
    (tmp_path / 'short.py').write_text(f'def g():\n{short}\n' + '\n' * 340)
    modules, functions = too_long(sorted(tmp_path.glob('*.py')), root=tmp_path)
    assert modules == {'long.py': 401}
    assert functions == {'long.py:C.f': 61}
