#!/usr/bin/env bash
# The project's test command (README, .ci/run): installs what the tests need, then runs every
# test of the workspace in release mode (the closed-loop scenario tests are long in debug).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --tests
# With the recording (sim-host's feature `recording`), whose tests need it.
cargo test --workspace --release --no-fail-fast --features sim-host/recording
# The loom models of the lock-free code (docs/DESIGN.md, "Verification").
bash scripts/loom.sh
# The benchmarks must keep building (criterion targets are not built by `cargo test`).
cargo bench -p benches --no-run
