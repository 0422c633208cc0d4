#!/usr/bin/env bash
# What sim-host's `recording` feature (crate telemetry: the MCAP writer, zstd, the WebSocket
# server) adds to a first build: in a fresh target folder, builds what it shares with the
# default build first, then times the feature's own crates on top. Prints both, in seconds.
#
#   bash scripts/build-cost.sh        (about 2.5 minutes on 2 cores; the folder is removed after)
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
export CARGO_TARGET_DIR="$dir"
t0=$(date +%s)
cargo build --release -q -p sim -p report
t1=$(date +%s)
cargo build --release -q -p telemetry
t2=$(date +%s)
echo "shared with the default build (sim, report): $((t1 - t0)) s; the recording feature's crates on top: $((t2 - t1)) s ($(nproc) CPUs)"
