#!/usr/bin/env bash
# Run a command inside the project's ROS 2 environment:
#   scripts/ros_env.sh <command> [args...]
# - activates the project venv (.venv, with ilc_motion installed editable); without a
#   sourced system ROS its prefix (the PyPI ROS wheels) is the ament underlay,
# - sources the colcon workspace overlay (ros_ws/install/setup.bash) if built,
# - keeps DDS discovery on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)
#   unless the caller already chose a range,
# - makes Fast DDS participants find each other within 0.5 s
#   (scripts/config/fastdds_discovery.xml) unless the caller chose a profiles file.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ -x "$root/.venv/bin/python" ]; then
  # shellcheck disable=SC1091
  source "$root/.venv/bin/activate"
fi
if [ -z "${ROS_DISTRO:-}" ] && [ -x "$root/.venv/bin/python" ]; then
  # The venv prefix holds the ament index of the PyPI ROS wheels: it is the underlay.
  case ":${AMENT_PREFIX_PATH:-}:" in
    *":$root/.venv:"*) ;;
    *) export AMENT_PREFIX_PATH="$root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
  esac
fi
if [ -f "$root/ros_ws/install/setup.bash" ]; then
  set +u  # colcon's setup.bash is not nounset-clean
  # shellcheck disable=SC1091
  source "$root/ros_ws/install/setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$root/scripts/config/fastdds_discovery.xml}"
exec "$@"
