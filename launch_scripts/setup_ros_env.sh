#!/usr/bin/env bash
# Sets up the ROS 2 Python environment that the rclpy tests and users' scripts need, idempotently:
#   1. a venv with rclpy + Fast DDS RMW + message packages + the colcon build set, from the ROS 2 Kilted
#      wheels, plus matplotlib for the plot scripts, at the versions pinned in requirements-ros.txt
#      (at ${CONTINUUM_ROS_VENV:-$HOME/.cache/continuum_control/ros-venv}, shared by every clone);
#   2. the wheels' hard-coded CMake paths rewritten to this machine's interpreter and numpy;
#   3. our interface package msg/ (continuum_msgs) built by colcon into
#      ${CONTINUUM_BUILD_DIR:-<repo>/target/ros} (outside the source tree).
# A second run with nothing changed is a fast no-op: each step leaves a stamp holding a hash of its inputs
# (requirement list, interpreter, this script; msg/ contents).
#
# Then: source launch_scripts/ros_env.sh
#
# Environment knobs:
#   CONTINUUM_ROS_VENV     venv location (default ~/.cache/continuum_control/ros-venv)
#   CONTINUUM_BUILD_DIR    colcon build/install/log base (default <repo>/target/ros)
#   CONTINUUM_PYTHON       interpreter to make the venv from (must be CPython 3.11: the wheels are cp311)
#   CONTINUUM_SETUP_FORCE=1  redo both steps even if the stamps match
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONTINUUM_ROS_VENV:-$HOME/.cache/continuum_control/ros-venv}"
BUILD="${CONTINUUM_BUILD_DIR:-$REPO/target/ros}"
REQ="$REPO/launch_scripts/requirements-ros.txt"
MSG_DIR="$REPO/msg"
SELF="$REPO/launch_scripts/setup_ros_env.sh"
# Bump when the venv recipe below changes in a way the requirement list does not show.
RECIPE_VERSION=2

say() { printf '[setup_ros_env] %s\n' "$*" >&2; }
DIED=0
die() {
  DIED=1
  printf '\n[setup_ros_env] ERROR: %s\n' "$*" >&2
  exit 1
}
trap 'rc=$?; if [ $rc -ne 0 ] && [ $DIED = 0 ]; then printf "[setup_ros_env] FAILED (exit %s) at line %s: %s\n" "$rc" "$LINENO" "$BASH_COMMAND" >&2; fi' EXIT

[ -f "$REQ" ] || die "missing $REQ (the pinned wheel list)"
[ -f "$MSG_DIR/package.xml" ] || die "missing $MSG_DIR/package.xml"

# ---------------------------------------------------------------------------------------------------
# Interpreter: the wheels are built for CPython 3.11 (cp311), so the venv needs a 3.11 with venv, ensurepip
# and its C headers (rosidl_generator_py compiles a C extension against them).
pick_python() {
  local cands=()
  [ -n "${CONTINUUM_PYTHON:-}" ] && cands+=("$CONTINUUM_PYTHON")
  cands+=(python3.11 python3 /usr/bin/python3.11 /usr/bin/python3)
  local p
  for p in "${cands[@]}"; do
    command -v "$p" >/dev/null 2>&1 || continue
    if "$p" - <<'EOF' >/dev/null 2>&1
import os, sys, sysconfig
assert sys.version_info[:2] == (3, 11)
import venv, ensurepip  # noqa: F401  (Debian splits these into python3-venv)
assert os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h"))
EOF
    then
      "$p" -c 'import sys; print(sys.executable)'
      return 0
    fi
  done
  return 1
}

stamp_of() { sha256sum | cut -c1-16; }

# ---------------------------------------------------------------------------------------------------
# Step 1+2: the venv (shared between clones, so guarded by a lock)
mkdir -p "$(dirname "$VENV")"
exec 9>"$VENV.lock"
if ! flock -w 1800 9; then die "could not lock $VENV.lock within 30 min (another setup hung?)"; fi

PY="$(pick_python)" || die "no usable CPython 3.11 found (need venv, ensurepip and Python.h).
  The ROS 2 Kilted wheels are cp311-only. On Debian: apt-get install python3.11-venv python3.11-dev
  (.ci/run does this), or point CONTINUUM_PYTHON at a 3.11 interpreter."
PY_ID="$("$PY" -c 'import sys; print(sys.version, sys.executable)')"
VENV_STAMP_WANT="$( { cat "$REQ"; echo "$PY_ID"; echo "recipe=$RECIPE_VERSION"; } | stamp_of)"
VENV_STAMP_FILE="$VENV/.continuum-venv-stamp"

venv_ok() {
  [ "${CONTINUUM_SETUP_FORCE:-0}" != 1 ] && [ -f "$VENV_STAMP_FILE" ] &&
    [ "$(cat "$VENV_STAMP_FILE")" = "$VENV_STAMP_WANT" ] && [ -x "$VENV/bin/python" ]
}

# What the ros-wheels-bootstrapper .pth hook would compute (it re-executes python once to set it);
# setting it ourselves plus its guard variable avoids the re-exec in our own calls.
# EXTRA_LD (optional) goes in front.
venv_env() {
  local sp="$VENV/lib/python3.11/site-packages" ld="${EXTRA_LD:+$EXTRA_LD:}$VENV/lib" d
  for d in "$sp"/ros_*.libs; do [ -d "$d" ] && ld="$ld:$d"; done
  env PATH="$VENV/bin:$PATH" LD_LIBRARY_PATH="$ld${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" \
    _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1 "$@"
}

T0=$(date +%s)
if venv_ok; then
  say "venv up to date: $VENV"
else
  say "creating venv $VENV from $PY"
  rm -rf "$VENV"
  "$PY" -m venv "$VENV" || die "python -m venv failed (on Debian: apt-get install python3.11-venv)"
  say "installing $(grep -cE '^[A-Za-z0-9]' "$REQ") pinned packages from requirements-ros.txt (about 1-2 min)"
  if ! venv_env "$VENV/bin/python" -m pip install --no-input -r "$REQ" >"$VENV/pip-install.log" 2>&1; then
    tail -n 40 "$VENV/pip-install.log" >&2
    die "pip install of the ROS 2 wheels failed; full log: $VENV/pip-install.log"
  fi

  say "rewriting the wheels' hard-coded CMake paths (/opt/python/cp311-cp311/...) to this venv"
  venv_env "$VENV/bin/python" - "$VENV" <<'EOF' || die "patching the CMake files failed"
import pathlib, sys, sysconfig
import numpy
venv = pathlib.Path(sys.argv[1])
subs = [
    # longest first: the numpy path contains the prefix of the include path's parent
    ("/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include", numpy.get_include()),
    ("/opt/python/cp311-cp311/include/python3.11", sysconfig.get_paths()["include"]),
]
changed = 0
left = []
for f in (venv / "share").rglob("*.cmake"):
    text = f.read_text(errors="surrogateescape")
    if "/opt/python/cp311" not in text:
        continue
    new = text
    for old, rep in subs:
        new = new.replace(old, rep)
    if new != text:
        f.write_text(new, errors="surrogateescape")
        changed += 1
    if "/opt/python/cp311" in new:
        left.append(str(f))
if left:
    sys.exit("unknown /opt/python/cp311 paths remain in: " + ", ".join(left[:5]))
print(f"[setup_ros_env] patched {changed} CMake files", file=sys.stderr)
EOF

  say "checking the runtime imports"
  venv_env "$VENV/bin/python" -c '
import rclpy, rclpy.executors, rclpy.parameter_client
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose
from visualization_msgs.msg import Marker
from rcl_interfaces.srv import GetParameters, SetParameters, ListParameters
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
import pytest, rosbags, numpy
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot  # the plot scripts (README "Plots")
' || die "the ROS 2 Python packages do not import in $VENV"
  echo "$VENV_STAMP_WANT" >"$VENV_STAMP_FILE"
  say "venv ready in $(($(date +%s) - T0)) s"
fi

flock -u 9 # the venv is done; the build below is per clone
exec 9>&-

# ---------------------------------------------------------------------------------------------------
# Step 3: colcon build of msg/ (per clone). The stamp covers msg/ contents and the venv it was built with.
T1=$(date +%s)
MSG_HASH="$( (cd "$MSG_DIR" && find . -path ./build -prune -o -type f -print | LC_ALL=C sort | xargs sha256sum) | stamp_of)"
BUILD_STAMP_WANT="$(printf '%s %s %s %s\n' "$MSG_HASH" "$VENV_STAMP_WANT" "$VENV" "$(sha256sum <"$SELF")" | stamp_of)"
BUILD_STAMP_FILE="$BUILD/.continuum-msgs-stamp"
INSTALL="$BUILD/install"
PKG_SITE="$INSTALL/continuum_msgs/lib/python3.11/site-packages"

if [ "${CONTINUUM_SETUP_FORCE:-0}" != 1 ] && [ -f "$BUILD_STAMP_FILE" ] &&
  [ "$(cat "$BUILD_STAMP_FILE")" = "$BUILD_STAMP_WANT" ] && [ -d "$PKG_SITE/continuum_msgs" ]; then
  say "continuum_msgs up to date: $INSTALL/continuum_msgs"
else
  say "building msg/ (continuum_msgs) with colcon into $BUILD"
  rm -rf "$BUILD/build" "$BUILD/install" "$BUILD/log" "$BUILD_STAMP_FILE"
  mkdir -p "$BUILD"
  if ! (cd "$BUILD" && venv_env AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" \
    "$VENV/bin/colcon" --log-base "$BUILD/log" build \
    --base-paths "$MSG_DIR" --build-base "$BUILD/build" --install-base "$INSTALL" \
    --event-handlers console_cohesion+ \
    --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF) >"$BUILD/colcon-build.log" 2>&1; then
    tail -n 60 "$BUILD/colcon-build.log" >&2
    die "colcon build of msg/ failed; full log: $BUILD/colcon-build.log.
  A CMake 'Could not find a package configuration file provided by X' means a wheel is missing:
  add ros-X (underscores as dashes) to requirements-ros.in/.txt."
  fi
  [ -d "$PKG_SITE/continuum_msgs" ] || die "colcon finished but $PKG_SITE/continuum_msgs is missing"

  say "checking that continuum_msgs imports"
  EXTRA_LD="$INSTALL/continuum_msgs/lib" venv_env AMENT_PREFIX_PATH="$INSTALL/continuum_msgs:$VENV" \
    PYTHONPATH="$PKG_SITE" "$VENV/bin/python" -c '
import rclpy
from continuum_msgs.msg import ShoulderSetpoint, ShoulderControllerState
s = ShoulderControllerState()
assert len(s.desired_angles) == 3 and len(s.commanded_forces) == 4
assert ShoulderControllerState.MODE_SAFE == 3
' || die "continuum_msgs was built but does not import (see above)"
  echo "$BUILD_STAMP_WANT" >"$BUILD_STAMP_FILE"
  say "continuum_msgs built in $(($(date +%s) - T1)) s"
fi

cat >&2 <<EOF
[setup_ros_env] ready.
  venv:            $VENV
  continuum_msgs:  $INSTALL/continuum_msgs
  activate with:   source $REPO/launch_scripts/ros_env.sh
EOF
