#!/usr/bin/env bash
# docs/PORTING.md's matrix, measured: every board's firmware built (as pil_host::ROWS says),
# its self-test run under QEMU, one line each, and the table after PORTING.md's
# `<!-- ports-table -->` marker rewritten. Exit 0 only when every board passed.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --quiet --release -p pil-host --bin ports -- --doc docs/PORTING.md
