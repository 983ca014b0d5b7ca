#!/usr/bin/env bash
# Sets up the ROS-free Python environment of tests/cyclone, idempotently: a venv (no rclpy, no ROS wheels) with
# Eclipse Cyclone DDS's Python binding and pytest at the versions pinned in requirements-cyclone.txt, at
# ${CONTINUUM_CYCLONE_VENV:-$HOME/.cache/continuum_control/cyclone-venv}. A second run with nothing changed is a
# fast no-op (a stamp holds a hash of the requirement list, the interpreter and this script).
#
# Then: "$CONTINUUM_CYCLONE_VENV/bin/python" -m pytest tests/cyclone   (launch_scripts/test.sh does it)
#
# Environment knobs:
#   CONTINUUM_CYCLONE_VENV  venv location (default ~/.cache/continuum_control/cyclone-venv)
#   CONTINUUM_PYTHON        interpreter to make the venv from (default python3)
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CONTINUUM_CYCLONE_VENV:-$HOME/.cache/continuum_control/cyclone-venv}"
REQ="$REPO/launch_scripts/requirements-cyclone.txt"
PY="${CONTINUUM_PYTHON:-python3}"
say() { printf '[setup_cyclone_env] %s\n' "$*" >&2; }

[ -f "$REQ" ] || { say "ERROR: missing $REQ"; exit 1; }
PY_PATH="$(command -v "$PY")" || { say "ERROR: no interpreter $PY"; exit 1; }
# (if that is itself a venv's python, e.g. with ros_env.sh sourced, make ours from the interpreter behind it)
PY_PATH="$("$PY_PATH" -c 'import sys; print(getattr(sys, "_base_executable", sys.executable))')"
HASH="$( (cat "$REQ" "${BASH_SOURCE[0]}"; "$PY_PATH" -c 'import sys; print(sys.version)') | sha256sum | cut -c1-16)"
STAMP="$VENV/.continuum-stamp"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$HASH" ] && "$VENV/bin/python" -c 'import cyclonedds.domain, pytest' 2>/dev/null; then
  say "venv $VENV up to date"
  exit 0
fi
say "creating venv $VENV from $PY_PATH"
rm -rf "$VENV"
"$PY_PATH" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQ"
"$VENV/bin/python" -c 'import cyclonedds.domain, pytest'
if "$VENV/bin/python" -c 'import rclpy' 2>/dev/null; then
  say "ERROR: rclpy is importable in $VENV: the Cyclone DDS test must run without ROS"
  exit 1
fi
echo "$HASH" > "$STAMP"
say "venv ready"
