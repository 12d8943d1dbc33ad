"""--help of the command-line tools names its outputs, exit codes and an example."""
from __future__ import annotations

import importlib

import pytest

pytest.importorskip('rclpy')  # the tools import the ROS packages (no ROS graph needed)

TOOLS = ['replay_bag', 'estimate_frequency_response', 'law_tables', 'demo_jtc_bag',
         'param_reference', 'soak']


@pytest.mark.parametrize('tool', TOOLS)
def test_help_names_outputs_exit_codes_and_an_example(tool: str, capsys, monkeypatch) -> None:
    module = importlib.import_module(f'ilc_motion.{tool}')
    with pytest.raises(SystemExit) as stop:
        module.main(['--help'])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for word in ('Exit codes', 'Example', 'Output'):
        assert word.lower() in text.lower(), f'{tool} --help does not say {word!r}:\n{text}'
