"""docs/PARAMETERS.md is what ilc_motion.param_reference makes from the ParamSpecs now."""
from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

import pytest

pytest.importorskip('rclpy')  # some node modules import rclpy (no ROS graph needed)

ROOT = Path(__file__).resolve().parents[4]


def _generator() -> ModuleType:
    return importlib.import_module('ilc_motion.param_reference')


def test_parameters_md_is_up_to_date() -> None:
    gen = _generator()
    written = (ROOT / 'docs' / 'PARAMETERS.md').read_text(encoding='utf-8')
    assert written == gen.render(), (
        f'docs/PARAMETERS.md is stale: run {gen.COMMAND}')


def test_every_declared_parameter_is_in_the_reference() -> None:
    gen = _generator()
    text = gen.render()
    for node, _package, module in gen.NODES:
        section = text.split(f'\n## {node}\n', 1)[1].split('\n## ', 1)[0]
        for s in importlib.import_module(module).PARAMETERS:
            assert f'| `{s.name}` |' in section, (node, s.name)


def test_check_mode_exit_codes(tmp_path: Path) -> None:
    gen = _generator()
    out = tmp_path / 'PARAMETERS.md'
    assert gen.main(['--check', '--out', str(out)]) == 1      # missing
    assert gen.main(['--out', str(out)]) == 0
    assert gen.main(['--check', '--out', str(out)]) == 0
    out.write_text(out.read_text(encoding='utf-8').replace('0.001', '0.002'), encoding='utf-8')
    assert gen.main(['--check', '--out', str(out)]) == 1
