#!/usr/bin/env bash
# Make the project venv (called by make; run it by hand the same way):
#   scripts/setup_venv.sh PYTHON VENV            create / update VENV
#   scripts/setup_venv.sh --check PYTHON VENV    only check that VENV was made with PYTHON
# PYTHON is a path or a command name (python3.12); a name that is not on PATH, or is a
# pyenv shim without that version selected, is looked up in pyenv's versions.
# Without a sourced ROS: everything from PyPI (ROS 2 Jazzy wheels included), then the
# wheels' CMake paths fixed (scripts/fix_wheel_cmake_paths.py says why).
# With a system Jazzy sourced: a venv that sees the system packages, plus the tools.
# The repository's own packages, ilc_motion included, are built by colcon (make build).
# Prints one line per phase; pip's and uv's full output goes to VENV/pip.log.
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

pinned() { sed -n "s/^$1==//p" "$root/constraints.txt"; }

# uv, with the indexes pip is configured with (scripts/uv_index_args.py), into the venv;
# its summary lines printed, its whole output in $venv/pip.log. Its cache: UV_CACHE_DIR,
# else PIP_CACHE_DIR/uv when PIP_CACHE_DIR is set (one knob for a fresh download).
uv_index=()      # uv's index options and pip's CA bundle, read once (read_uv_config)
uv_cert=
uv_config_read=0
read_uv_config() {
  local out with="$venv/bin/python"
  [ "$uv_config_read" = 1 ] && return 0
  [ -x "$venv/bin/pip" ] || with="$python"   # pip's configuration, read by a pip that exists
  out="$("$with" "$root/scripts/uv_index_args.py")" || return 1
  [ -z "$out" ] || mapfile -t uv_index <<<"$out"
  uv_cert="$("$with" "$root/scripts/uv_index_args.py" --cert)" || return 1
  uv_config_read=1
}

uv_quietly() {
  local log="$venv/pip.log" status=0 from
  read_uv_config || return 1
  echo "--- uv pip install ${uv_index[*]} $*" >>"$log"
  from=$(($(wc -l <"$log") + 1))
  if [ -z "${UV_CACHE_DIR:-}" ] && [ -n "${PIP_CACHE_DIR:-}" ]; then
    export UV_CACHE_DIR="$PIP_CACHE_DIR/uv"
  fi
  # --link-mode copy: scripts/fix_wheel_cmake_paths.py edits installed files, which must
  # not be hard links into uv's cache.
  SSL_CERT_FILE="${SSL_CERT_FILE:-$uv_cert}" "$venv/bin/uv" pip install \
      --python "$venv/bin/python" --no-progress --link-mode copy \
      --index-strategy unsafe-best-match "${uv_index[@]}" "$@" >>"$log" 2>&1 || status=$?
  if [ "$status" -ne 0 ]; then
    grep -v "is ignored: it is neither a file nor a directory" "$log" | tail -n 15 \
      | cut -c 1-300 >&2
    return "$status"
  fi
  tail -n "+$from" "$log" \
    | sed -n -E 's/^(Resolved|Prepared|Uninstalled|Installed|Audited|Checked) /  uv: \L\1\E /p'
}

# The pinned packages (requirements.txt + constraints.txt), pip pinned among them. uv
# installs them several times faster than pip (which asks every index for every
# package, one after another); pip, from the venv, when uv cannot be had or fails.
# Neither byte-compiles: compile_site_packages does the ~2,600 modules that runs import,
# on every core (pip would do all ~5,000 on one).
install_pinned() {
  local files=(-r "$root/requirements.txt" -c "$root/constraints.txt")
  echo "venv: installing the pinned packages with uv (requirements.txt + constraints.txt)"
  if install_uv && uv_quietly "${files[@]}" "pip==$(pinned pip)"; then
    return 0
  fi
  echo "venv: uv failed (its output: $venv/pip.log); installing with pip (~1 min from nothing)"
  "$venv/bin/python" -m pip --version >/dev/null 2>&1 \
    || "$venv/bin/python" -m ensurepip --default-pip >>"$venv/pip.log" 2>&1
  pip_quietly install --upgrade "pip==$(pinned pip)"
  pip_quietly install --no-compile "${files[@]}"
}

# uv into the venv: by the venv's pip if it has one, else by the base Python's (pip >=
# 22.3 installs into another environment: --python), so that the venv is made without
# pip (ensurepip costs seconds; uv then installs the pinned pip).
install_uv() {
  local log="$venv/pip.log" pip=("$venv/bin/python" -m pip)
  [ -x "$venv/bin/pip" ] || pip=("$python" -m pip --python "$venv/bin/python")
  echo "--- ${pip[*]} install uv" >>"$log"
  if ! "${pip[@]}" install --disable-pip-version-check --progress-bar off --no-compile \
      --no-deps "uv==$(pinned uv)" >>"$log" 2>&1; then
    grep -v "is ignored: it is neither a file nor a directory" "$log" | tail -n 5 \
      | cut -c 1-300 >&2
    return 1
  fi
}

# Does the base Python's pip install into another environment (pip >= 22.3: --python)?
base_pip_targets() { "$python" -m pip --python "$python" --version >/dev/null 2>&1; }

# Earlier venvs had ilc_motion installed editable from scripts/ilc_motion; it is a ROS
# package now (ros_ws/src/ilc_motion, built by colcon): remove that install if present.
remove_old_ilc_motion() {
  "$venv/bin/python" -m pip --version >/dev/null 2>&1 || return 0
  if "$venv/bin/python" -m pip show --quiet ilc-motion-tools >/dev/null 2>&1; then
    echo "venv: removing the old editable install of ilc_motion (now built by colcon)"
    "$venv/bin/python" -m pip uninstall --quiet --yes ilc-motion-tools >>"$venv/pip.log" 2>&1
  fi
}

# Byte-compile the venv's packages (one process per core). Python writes no .pyc files of its own
# where PYTHONDONTWRITEBYTECODE=1 (some machines set it), so without them every process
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
  remove_old_ilc_motion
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
  if base_pip_targets; then
    "$python" -m venv --without-pip "$venv"
  else
    "$python" -m venv "$venv"
  fi
fi
: >"$venv/pip.log"
install_pinned
compile_site_packages
echo "venv: pointing the ROS wheels' CMake files at this Python"
"$venv/bin/python" "$root/scripts/fix_wheel_cmake_paths.py" "$venv"
remove_old_ilc_motion
echo "venv: ready in $((SECONDS - start)) s ($("$venv/bin/python" --version 2>&1))"
