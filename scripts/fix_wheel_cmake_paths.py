"""Point the PyPI ROS wheels' CMake exports at this venv's Python and numpy headers.

Why: the ``ros-jazzy-*`` wheels were built in a manylinux container, and their
exported CMake targets (e.g. ``std_msgs::std_msgs__rosidl_generator_py`` in
``share/std_msgs/cmake/export_std_msgs__rosidl_generator_pyExport.cmake``) name
that builder's include folders, ``/opt/python/cp311-cp311/include/python3.11`` and
``.../site-packages/numpy/_core/include``, which do not exist here. Any ament_cmake
package that links them (``rosidl_generate_interfaces`` of ``ilc_interfaces``)
then fails to configure. This rewrites those two paths, in the venv's
``share/*/cmake/*.cmake`` files only, to ``sysconfig.get_paths()["include"]`` and
``numpy.get_include()`` of the Python running this script.

Idempotent: a rewritten file no longer matches, so a second run changes nothing.
Not needed (and not run) with a sourced system ROS 2, whose paths are right.

Usage: ``.venv/bin/python scripts/fix_wheel_cmake_paths.py [VENV]`` (default: the
prefix of the running Python).
"""
from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

# the wheel builder's folders: /opt/python/cp3XX-cp3XX/{include/python3.XX, lib/...}
_BUILDER = r'/opt/python/cp3\d+-cp3\d+'
PYTHON_INCLUDE = re.compile(_BUILDER + r'/include/python3\.\d+t?')
NUMPY_INCLUDE = re.compile(_BUILDER + r'/lib/python3\.\d+t?/site-packages/numpy/_core/include')


def rewrite(text: str, python_include: str, numpy_include: str) -> str:
    """``text`` with the builder's Python and numpy include folders replaced."""
    text = NUMPY_INCLUDE.sub(lambda _: numpy_include, text)
    return PYTHON_INCLUDE.sub(lambda _: python_include, text)


def fix_venv(venv: Path, python_include: str, numpy_include: str) -> list[Path]:
    """Rewrite the venv's ``share/*/cmake/*.cmake`` files; return those changed."""
    changed = []
    for path in sorted(venv.glob('share/*/cmake/*.cmake')):
        text = path.read_text(encoding='utf-8')
        new = rewrite(text, python_include, numpy_include)
        if new != text:
            path.write_text(new, encoding='utf-8')
            changed.append(path)
    return changed


def main(argv: list[str]) -> int:
    import numpy
    venv = Path(argv[1]) if len(argv) > 1 else Path(sys.prefix)
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    for folder in (python_include, numpy_include):
        if not Path(folder, 'Python.h' if folder == python_include else 'numpy').exists():
            print(f'fix_wheel_cmake_paths: {folder} has no headers; '
                  'install the Python development headers', file=sys.stderr)
            return 1
    changed = fix_venv(venv, python_include, numpy_include)
    print(f'  wheel CMake paths: {len(changed)} files pointed at {python_include} '
          f'and {numpy_include}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
