# The environment every trav_nav command runs in: make's targets, and the `trav_nav` command that
# `make setup` writes into .venv/bin. Source it (`source scripts/env.bash`) after `make setup`.
#
# The venv first on PATH; the catkin workspace (.ws) sourced, so that roslaunch, rostest and
# rospack find the package and move_base; MuJoCo rendering offscreen through OSMesa (no display,
# no GPU; set MUJOCO_GL=egl beforehand for a GPU); malloc settings that keep freed memory for
# reuse (first-touch page faults dominate CPU inference on these machines; see DESIGN.md);
# ROS logs under .ws/ros_home instead of ~/.ros.
_trav_nav_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$_trav_nav_root/.ws/devel/setup.bash" ]; then
  echo "trav_nav: no catkin workspace in $_trav_nav_root/.ws; run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
export PATH="$_trav_nav_root/.venv/bin:$PATH"
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-$MUJOCO_GL}"
export MALLOC_MMAP_THRESHOLD_=1000000000 MALLOC_TRIM_THRESHOLD_=1000000000 MALLOC_TOP_PAD_=268435456
export PYTHONDONTWRITEBYTECODE=1
export ROS_HOME="${ROS_HOME:-$_trav_nav_root/.ws/ros_home}"
# catkin's setup.bash passes its positional arguments on to setup.sh: source it from a function
# called without any, so that the caller's arguments (a script's "$@") never reach it.
_trav_nav_source_ws() {
  # shellcheck disable=SC1091
  source "$_trav_nav_root/.ws/devel/setup.bash"
}
_trav_nav_source_ws
unset -f _trav_nav_source_ws
# roscd, rosls, ... are shell functions of rosbash (Noetic's setup.bash sources them; Debian puts
# them with bash's completions).
if [ -f /usr/share/bash-completion/completions/rosbash ] && ! type roscd >/dev/null 2>&1; then
  # shellcheck disable=SC1091
  source /usr/share/bash-completion/completions/rosbash
fi
unset _trav_nav_root
