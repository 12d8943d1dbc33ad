"""--help of every command-line tool names its inputs, outputs, exit codes and an example.

The tools are read from setup.py's console_scripts, so a new tool cannot be missed.
"""
from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

pytest.importorskip('rclpy')  # the tools import the ROS packages (no ROS graph needed)

SETUP = Path(__file__).resolve().parents[1] / 'setup.py'
#: (command, module) of every console_scripts entry ``name = ilc_motion.module:main``.
TOOLS = re.findall(r"'(\w+) = ilc_motion\.(\w+):main'", SETUP.read_text(encoding='utf-8'))
IDS = [name for name, _ in TOOLS]


def test_every_console_script_is_read() -> None:
    entries = re.findall(r"'\w+ = [\w.]+:\w+'", SETUP.read_text(encoding='utf-8'))
    assert len(TOOLS) == len(entries) >= 12, (TOOLS, entries)


def _help(module_name: str, capsys: pytest.CaptureFixture[str]) -> str:
    module = importlib.import_module(f'ilc_motion.{module_name}')
    with pytest.raises(SystemExit) as stop:
        module.main(['--help'])
    assert stop.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize(('tool', 'module_name'), TOOLS, ids=IDS)
def test_help_names_inputs_outputs_exit_codes_and_an_example(
        tool: str, module_name: str, capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(module_name, capsys)
    for word in ('Input', 'Output', 'Exit codes', 'Example'):
        assert word.lower() in text.lower(), f'{tool} --help does not say {word!r}:\n{text}'


@pytest.mark.parametrize(('tool', 'module_name'), TOOLS, ids=IDS)
def test_help_gives_the_true_exit_code_of_a_usage_error(
        tool: str, module_name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The code an unknown option exits with is one the help's exit codes list."""
    text = _help(module_name, capsys)
    module = importlib.import_module(f'ilc_motion.{module_name}')
    with pytest.raises(SystemExit) as stop:
        module.main(['--no-such-option'])
    capsys.readouterr()
    code = stop.value.code
    assert code not in (0, None)
    codes = text[text.lower().index('exit codes'):].split('\n\n')[0]
    assert re.search(rf'\b{code}\b', codes), (
        f'{tool} exits {code} on a usage error; its --help says: {codes!r}')
