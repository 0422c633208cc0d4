#!/usr/bin/env bash
# Runs the six shipped sweeps (scenarios/sweeps/) into results/sweeps/ and copies their figures
# into docs/figures/sweeps/, which docs/RESULTS.md shows; prints each report's tables. About 20 s
# on 2 cores. Refresh docs/RESULTS.md's tables from the printed ones after a change that can move
# them.
set -euo pipefail
cd "$(dirname "$0")/.."
target=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p sim-host
for s in fig5-paper-vs-baseline delay-amplitude-scan period-scan loss-scan ddot-estimate forms-and-parameterizations; do
    out=results/sweeps/$s
    "$target/release/sim-host" sweep --spec "scenarios/sweeps/$s.toml" --out "$out" --force
    mkdir -p "docs/figures/sweeps/$s"
    cp "$out"/figures/*.png "docs/figures/sweeps/$s/"
    echo; echo "## $s"; sed -n '/^| grid point/,/^$/p' "$out/report.md"
done
