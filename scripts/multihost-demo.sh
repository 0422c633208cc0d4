#!/usr/bin/env bash
# Two test hosts on this machine, and a run across them (docs/HIL.md, "Across hosts"): builds
# `multihost-demo` and `sim-host` (if stale) and runs the demo with the arguments given.
# `multihost-demo --help` lists them; scripts/netns.sh is its namespace plumbing. Exit 0 when
# the run went as it should, 77 (and why) where namespaces cannot be made (not root).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cargo build --quiet --release --manifest-path "$root/Cargo.toml" -p sim-host -p multihost
exec "${CARGO_TARGET_DIR:-$root/target}/release/multihost-demo" "$@"
