# Source me (bash or zsh):  source launch_scripts/ros_env.sh
# Puts the ROS 2 Python environment that launch_scripts/setup_ros_env.sh made (venv + our continuum_msgs) into
# this shell: rclpy, the Fast DDS RMW, the message packages, pytest, rosbags, colcon. Discovery stays on loopback.
# Respects an existing ROS_DOMAIN_ID (default 0), CONTINUUM_ROS_VENV and CONTINUUM_BUILD_DIR.
# Idempotent: sourcing it twice does not grow the paths.

if [ -n "${BASH_SOURCE:-}" ]; then
  _cc_here="${BASH_SOURCE[0]}"
elif [ -n "${ZSH_VERSION:-}" ]; then
  _cc_here="${(%):-%x}"
else
  _cc_here="$0"
fi
_cc_repo="$(cd "$(dirname "$_cc_here")/.." && pwd)"
_cc_venv="${CONTINUUM_ROS_VENV:-$HOME/.cache/continuum_control/ros-venv}"
_cc_build="${CONTINUUM_BUILD_DIR:-$_cc_repo/target/ros}"
_cc_pkg="$_cc_build/install/continuum_msgs"

if [ ! -x "$_cc_venv/bin/python" ] || [ ! -d "$_cc_pkg/lib/python3.11/site-packages/continuum_msgs" ]; then
  echo "ros_env.sh: the ROS 2 environment is not set up (no $_cc_venv or $_cc_pkg)." >&2
  echo "ros_env.sh: run  $_cc_repo/launch_scripts/setup_ros_env.sh  first." >&2
  unset _cc_here _cc_repo _cc_venv _cc_build _cc_pkg
  return 1 2>/dev/null || exit 1
fi

# prepend DIR to the colon list named VAR, unless already there
_cc_prepend() {
  eval "_cc_cur=\${$1:-}"
  case ":$_cc_cur:" in
    *":$2:"*) ;;
    *) eval "export $1=\"$2\${_cc_cur:+:\$_cc_cur}\"" ;;
  esac
}

# Libraries: what the ros-wheels-bootstrapper .pth hook computes (venv/lib and site-packages/ros_*.libs);
# with its guard variable set, python does not re-execute itself on every start.
for _cc_d in "$_cc_venv"/lib/python3.11/site-packages/ros_*.libs; do
  [ -d "$_cc_d" ] && _cc_prepend LD_LIBRARY_PATH "$_cc_d"
done
_cc_prepend LD_LIBRARY_PATH "$_cc_venv/lib"
_cc_prepend LD_LIBRARY_PATH "$_cc_pkg/lib"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

_cc_prepend AMENT_PREFIX_PATH "$_cc_venv"
_cc_prepend AMENT_PREFIX_PATH "$_cc_pkg"
_cc_prepend CMAKE_PREFIX_PATH "$_cc_venv"
# colcon's setup scripts do not set PYTHONPATH for this layout, so we do
_cc_prepend PYTHONPATH "$_cc_pkg/lib/python3.11/site-packages"
_cc_prepend PATH "$_cc_venv/bin"
export VIRTUAL_ENV="$_cc_venv"

export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
# Keep discovery and traffic on loopback. Kilted reads ROS_AUTOMATIC_DISCOVERY_RANGE; ROS_LOCALHOST_ONLY is
# its deprecated predecessor (older tools and ros2-client users may still look at it).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOCALHOST_ONLY="${ROS_LOCALHOST_ONLY:-1}"
export CONTINUUM_ROS_VENV="$_cc_venv"
export CONTINUUM_BUILD_DIR="$_cc_build"
export CONTINUUM_MSGS_PREFIX="$_cc_pkg"

unset -f _cc_prepend
unset _cc_here _cc_repo _cc_venv _cc_build _cc_pkg _cc_d _cc_cur
