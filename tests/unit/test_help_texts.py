"""--help of the command-line tools names its outputs, exit codes and an example."""
from __future__ import annotations

import importlib.util
from pathlib import Path
import sys

import pytest

pytest.importorskip('rclpy')  # the tools import the ROS packages (no ROS graph needed)

ROOT = Path(__file__).resolve().parents[2]
TOOLS = ['replay_bag', 'estimate_frequency_response', 'law_tables', 'demo_jtc_bag',
         'param_reference', 'soak']


@pytest.mark.parametrize('tool', TOOLS)
def test_help_names_outputs_exit_codes_and_an_example(tool: str, capsys, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT / 'scripts'))      # soak imports run_experiment
    spec = importlib.util.spec_from_file_location(f'help_{tool}', ROOT / 'scripts' / f'{tool}.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)    # dataclasses look the module up
    spec.loader.exec_module(module)
    with pytest.raises(SystemExit) as stop:
        module.main(['--help'])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for word in ('Exit codes', 'Example', 'Output'):
        assert word.lower() in text.lower(), f'{tool} --help does not say {word!r}:\n{text}'
