#!/usr/bin/env bash
# THE test command of continuum_control:
#   1. set up the ROS 2 Python environment (launch_scripts/setup_ros_env.sh; a fast no-op when already done)
#   2. cargo build --release --bins
#   3. cargo test --release            (every Rust test)
#   4. pytest tests/rclpy              (real rclpy over DDS on loopback against our Rust nodes)
# Exits non-zero if any step fails. Steps 3 and 4 both run even if one of them fails; a failed set-up or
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

section "1/4 ROS 2 Python environment (setup_ros_env.sh)"
if ! run_step "setup_ros_env" "$REPO/launch_scripts/setup_ros_env.sh"; then summary; exit 1; fi
# shellcheck source=launch_scripts/ros_env.sh
if ! source "$REPO/launch_scripts/ros_env.sh"; then record "source ros_env.sh" 1 0; summary; exit 1; fi
python -c 'import rclpy, continuum_msgs.msg' || { record "import rclpy/continuum_msgs" 1 0; summary; exit 1; }

section "2/4 cargo build --release --bins"
if ! run_step "cargo build --release --bins" cargo build --release --bins; then summary; exit 1; fi

section "3/4 cargo test --release"
if [ "${CONTINUUM_SKIP_CARGO_TEST:-0}" = 1 ] && [ "${CI:-}" != true ]; then
  echo "skipped by CONTINUUM_SKIP_CARGO_TEST=1"; RESULTS+=("SKIP  cargo test --release (CONTINUUM_SKIP_CARGO_TEST=1)")
else
  run_step "cargo test --release" cargo test --release
fi

section "4/4 pytest tests/rclpy (ROS_DOMAIN_ID ${CONTINUUM_TEST_DOMAIN_ID:-random})"
run_step "pytest tests/rclpy" python -m pytest tests/rclpy -v "$@"

summary
exit "$FAILED"
