"""scripts/fix_wheel_cmake_paths.py: the wheel builder's include folders are
rewritten in share/*/cmake/*.cmake only, and a second run changes nothing.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest

EXPORT = ('  INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
          '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n')


@pytest.fixture(scope='module')
def fix_venv(load_script) -> Callable[..., list[Path]]:
    """fix_venv of scripts/fix_wheel_cmake_paths.py, the function under test."""
    return load_script('fix_wheel_cmake_paths').fix_venv


def test_rewrites_the_two_paths_once(fix_venv, tmp_path: Path) -> None:
    cmake = tmp_path / 'share' / 'std_msgs' / 'cmake' / 'export_pyExport.cmake'
    cmake.parent.mkdir(parents=True)
    cmake.write_text('set_target_properties(x PROPERTIES\n' + EXPORT + ')\n')
    index = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'parent_prefix_path' / 'x'
    index.parent.mkdir(parents=True)
    index.write_text('/opt/python/cp311-cp311')  # not a CMake file: left alone

    changed = fix_venv(tmp_path, '/here/include/python3.12', '/venv/numpy/_core/include')

    assert changed == [cmake]
    assert cmake.read_text() == ('set_target_properties(x PROPERTIES\n'
                                 '  INTERFACE_INCLUDE_DIRECTORIES "/here/include/python3.12;'
                                 '/venv/numpy/_core/include"\n)\n')
    assert index.read_text() == '/opt/python/cp311-cp311'
    assert fix_venv(tmp_path, '/here/include/python3.12', '/venv/numpy/_core/include') == []
