#!/usr/bin/env bash
# Run a command inside the project's ROS 2 environment: the virtual environment with the Jazzy
# wheels, the colcon install space, and discovery restricted to this machine (docs/design.md §7).
# Usage: scripts/ros_env.sh COMMAND [ARGS...]
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${APF_VENV:-$root/.venv}"
# shellcheck disable=SC1091
source "$venv/bin/activate"
# The ament index must see the venv's ROS tree, or nav_msgs & co. are not found.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
if [ -f "$root/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$root/install/setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$root/src/apf_msgs_py/dds/fastdds_localhost.xml}"
# Numba's cache checks only the timestamp of a kernel's own file, not of the kernels it inlines
# from other modules (the runner inlines the planner's): a cache folder per digest of every kernel
# source (every core, and the sim and worlds rooms of apf_experiments) keeps an edit from
# running stale machine code.
digest="$( { find "$root/src" -path "*/core/*.py"; find "$root/src/apf_experiments/apf_experiments/sim" "$root/src/apf_experiments/apf_experiments/worlds" -name "*.py"; } 2>/dev/null | LC_ALL=C sort | xargs cat | cksum | cut -d" " -f1)"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$root/build/numba_cache/$digest}"
export PYTHONUNBUFFERED=1
exec "$@"
