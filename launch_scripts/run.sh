#!/usr/bin/env bash
# THE run command of continuum_control: builds every node (release) and starts the whole graph (shoulder, snake
# and rod systems with their fake hardware) or one system, over the DDS embedded in the nodes (no ROS install
# needed), with a live status line per system. Ctrl-C stops it cleanly.
#   launch_scripts/run.sh [system|launch-file.yaml] [continuum launch options...]   (default: all)
#   launch_scripts/run.sh all --record bags/run1      # also record a rosbag2 bag
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
system="${1:-all}"
[ $# -gt 0 ] && shift
cargo build --release --bins --quiet
exec "$REPO/target/release/continuum" launch "$system" "$@"
