#!/usr/bin/env bash
# THE test command of continuum_control:
#   1. set up the ROS 2 Python environment (launch_scripts/setup_ros_env.sh; a fast no-op when already done)
#   2. cargo build --release --bins
#   3. cargo test --release            (every Rust test)
#   4. pytest tests/rclpy              (real rclpy over DDS on loopback against our Rust nodes)
#   5. pytest tests/cyclone            (Eclipse Cyclone DDS, no ROS: its own venv, launch_scripts/setup_cyclone_env.sh)
# Exits non-zero if any step fails. Steps 3, 4 and 5 all run even if one of them fails; a failed set-up or
# build stops the run. Extra arguments go to pytest (e.g. launch_scripts/test.sh -k latency).
# Knobs: CONTINUUM_TEST_DOMAIN_ID (ROS domain for the rclpy tests; default random 1..101),
#        CONTINUUM_SKIP_CARGO_TEST=1 (only for iterating on the rclpy tests by hand; CI never sets it).
set -uo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

section() { printf '\n======================================================================\n== %s\n======================================================================\n' "$*"; }
declare -a RESULTS=()
FAILED=0
record() { # name rc seconds
  if [ "$2" -eq 0 ]; then RESULTS+=("PASS  $1 ($3 s)"); else RESULTS+=("FAIL  $1 (exit $2, $3 s)"); FAILED=1; fi
}
summary() {
  section "summary"
  printf '%s\n' "${RESULTS[@]}"
  if [ "$FAILED" -ne 0 ]; then echo "test.sh: FAILED"; else echo "test.sh: all steps passed"; fi
}
run_step() { # name cmd...
  local name="$1"; shift
  local t0=$SECONDS rc
  "$@"; rc=$?
  record "$name" "$rc" "$((SECONDS - t0))"
  return "$rc"
}

section "1/5 ROS 2 Python environment (setup_ros_env.sh) and the Cyclone DDS venv (setup_cyclone_env.sh)"
if ! run_step "setup_ros_env" "$REPO/launch_scripts/setup_ros_env.sh"; then summary; exit 1; fi
if ! run_step "setup_cyclone_env" "$REPO/launch_scripts/setup_cyclone_env.sh"; then summary; exit 1; fi
CYCLONE_PY="${CONTINUUM_CYCLONE_VENV:-$HOME/.cache/continuum_control/cyclone-venv}/bin/python"
# shellcheck source=launch_scripts/ros_env.sh
if ! source "$REPO/launch_scripts/ros_env.sh"; then record "source ros_env.sh" 1 0; summary; exit 1; fi
python -c 'import rclpy, continuum_msgs.msg' || { record "import rclpy/continuum_msgs" 1 0; summary; exit 1; }

section "2/5 cargo build --release --bins"
if ! run_step "cargo build --release --bins" cargo build --release --bins; then summary; exit 1; fi

section "3/5 cargo test --release"
if [ "${CONTINUUM_SKIP_CARGO_TEST:-0}" = 1 ] && [ "${CI:-}" != true ]; then
  echo "skipped by CONTINUUM_SKIP_CARGO_TEST=1"; RESULTS+=("SKIP  cargo test --release (CONTINUUM_SKIP_CARGO_TEST=1)")
else
  run_step "cargo test --release" cargo test --release
fi

section "4/5 pytest tests/rclpy (ROS_DOMAIN_ID ${CONTINUUM_TEST_DOMAIN_ID:-random})"
run_step "pytest tests/rclpy" python -m pytest tests/rclpy -v "$@"

section "5/5 pytest tests/cyclone (Cyclone DDS against our nodes, no ROS in that venv)"
run_step "pytest tests/cyclone" env -u PYTHONPATH -u AMENT_PREFIX_PATH -u LD_LIBRARY_PATH \
  "$CYCLONE_PY" -m pytest tests/cyclone -v -p no:cacheprovider

summary
exit "$FAILED"
