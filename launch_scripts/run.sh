#!/usr/bin/env bash
# THE run command of continuum_control: builds every node (release) and starts a system against fake hardware,
# over the DDS embedded in the nodes (no ROS install needed). Ctrl-C stops it cleanly.
#   launch_scripts/run.sh [system|launch-file.yaml] [continuum launch options...]   (default system: shoulder)
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
system="${1:-shoulder}"
[ $# -gt 0 ] && shift
cargo build --release --bins --quiet
exec "$REPO/target/release/continuum" launch "$system" "$@"
