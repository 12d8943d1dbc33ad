#!/usr/bin/env bash
# Make the project venv (called by make; run it by hand the same way):
#   scripts/setup_venv.sh PYTHON VENV            create / update VENV
#   scripts/setup_venv.sh --check PYTHON VENV    only check that VENV was made with PYTHON
# PYTHON is a path or a command name (python3.12); a name that is not on PATH, or is a
# pyenv shim without that version selected, is looked up in pyenv's versions.
# Without a sourced ROS: everything from PyPI (ROS 2 Jazzy wheels included), then the
# wheels' CMake paths fixed (scripts/fix_wheel_cmake_paths.py says why).
# With a system Jazzy sourced: a venv that sees the system packages, plus the tools.
# Both end with the repository's package ilc_motion installed editable (pyproject.toml).
# Prints one line per phase; pip's full output goes to VENV/pip.log.
set -euo pipefail

check_only=0
if [ "${1:-}" = --check ]; then check_only=1; shift; fi
want="${1:?usage: setup_venv.sh [--check] PYTHON VENV}"
venv="${2:?usage: setup_venv.sh [--check] PYTHON VENV}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# Print the absolute path of a Python that runs, for a path or a command name.
resolve_python() {
  local name="$1" candidate tried=()
  if [[ "$name" == */* ]]; then
    candidate="$name"
  else
    candidate="$(command -v "$name" 2>/dev/null || true)"
  fi
  if [ -n "$candidate" ] && "$candidate" -c 'import sys' >/dev/null 2>&1; then
    "$candidate" -c 'import sys; print(sys.executable)'
    return 0
  fi
  tried+=("${candidate:-$name (not on PATH)}")
  if [[ "$name" != */* ]] && command -v pyenv >/dev/null 2>&1; then
    # highest pyenv version that has this command, e.g. versions/3.12.1/bin/python3.12
    for candidate in $(ls -d "$(pyenv root)"/versions/*/bin/"$name" 2>/dev/null | sort -rV); do
      if "$candidate" -c 'import sys' >/dev/null 2>&1; then
        echo "$candidate"
        return 0
      fi
      tried+=("$candidate")
    done
  fi
  echo "error: PYTHON=$name: no working Python found (tried: ${tried[*]})." >&2
  echo "       Give a path (make PYTHON=/usr/bin/python3.12) or an installed name." >&2
  return 1
}

version_of() { "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])'; }

# pip with one progress line per 25 packages collected; the whole output in $venv/pip.log.
pip_quietly() {
  local log="$venv/pip.log" status=0
  echo "--- pip $*" >>"$log"
  "$venv/bin/python" -m pip "$1" --disable-pip-version-check --progress-bar off "${@:2}" 2>&1 \
    | tee -a "$log" | awk '
      /^Collecting / { n++; if (n % 25 == 0) printf "  pip: %d packages collected ...\n", n; fflush() }
      /^Installing collected packages/ { print "  pip: installing ..."; fflush() }
      /^Successfully installed/ { printf "  pip: installed %d packages\n", NF - 2; fflush() }
      /^ERROR/ { print; fflush() }' || status=$?
  if [ "$status" -ne 0 ]; then
    echo "pip failed (exit $status); its last lines (all in $log):" >&2
    grep -v "is ignored: it is neither a file nor a directory" "$log" | tail -n 30 >&2
    return "$status"
  fi
}

# The repository's package ilc_motion (scripts/ilc_motion, pyproject.toml), editable: the
# scripts, tests and benchmarks import it from the venv. No build isolation, so the pinned
# setuptools builds it and pip fetches nothing unpinned; no dependencies (pinned above).
install_ilc_motion() {
  echo "venv: installing ilc_motion (scripts/ilc_motion, editable)"
  pip_quietly install --no-deps --no-build-isolation -e "$root"
}

# Byte-compile the venv's packages (one process per core). Python writes no .pyc files of its own
# where PYTHONDONTWRITEBYTECODE=1 (it is set on this VM), so without them every process
# compiled numpy and scipy from source at each start: lockstep_host's imports took 3.2 s
# instead of 1.0 s, the design check's 7.6 s instead of 0.8 s. Left out (a module of
# them that a run imports is still compiled in memory): tests, pip, type checkers,
# fonts, docs and coverage tools. setuptools and colcon are kept: colcon build runs them.
compile_site_packages() {
  local site start=$SECONDS
  site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  echo "venv: byte-compiling $site"
  "$venv/bin/python" -m compileall -q -j 0 \
    -x '/(tests?|pip|mypy|mypyc|fontTools|pygments|docutils|coverage)/' \
    "$site" >/dev/null
  echo "  compiled in $((SECONDS - start)) s"
}

if [ -n "${ROS_DISTRO:-}" ]; then
  # System Jazzy: its own python3 (the one its packages are built for).
  [ "$check_only" = 1 ] && exit 0
  echo "venv: system ROS 2 $ROS_DISTRO sourced: $venv with system site packages + tools"
  test -x "$venv/bin/python" || python3 -m venv --system-site-packages "$venv"
  "$venv/bin/python" -m pip install --quiet -r "$root/requirements-tools.txt"
  compile_site_packages
  install_ilc_motion
  exit 0
fi

python="$(resolve_python "$want")"
if [ -x "$venv/bin/python" ]; then
  have="$(version_of "$venv/bin/python")"
  if [ "$have" != "$(version_of "$python")" ]; then
    echo "error: $venv was made with Python $have, but PYTHON=$want is Python $(version_of "$python")." >&2
    echo "       Remove it first (make distclean), or pass PYTHON for Python $have." >&2
    exit 1
  fi
fi
[ "$check_only" = 1 ] && exit 0

start=$SECONDS
if [ ! -x "$venv/bin/python" ]; then
  echo "venv: creating $venv with $python ($("$python" --version 2>&1))"
  "$python" -m venv "$venv"
fi
: >"$venv/pip.log"
echo "venv: upgrading pip"
pip_quietly install --upgrade pip
echo "venv: installing the pinned packages (requirements.txt + constraints.txt; ~1 min from nothing)"
# --no-compile: pip would byte-compile all ~5,000 modules on one core (13 s here);
# compile_site_packages does the ~2,600 that runs import, on both cores.
pip_quietly install --no-compile -r "$root/requirements.txt" -c "$root/constraints.txt"
compile_site_packages
echo "venv: pointing the ROS wheels' CMake files at this Python"
"$venv/bin/python" "$root/scripts/fix_wheel_cmake_paths.py" "$venv"
install_ilc_motion
echo "venv: ready in $((SECONDS - start)) s ($("$venv/bin/python" --version 2>&1))"
