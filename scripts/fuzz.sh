#!/usr/bin/env bash
# Fuzzes every target of fuzz/ (cargo-fuzz, libFuzzer; docs/FUZZING.md) for SECONDS each.
#
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]     SECONDS: 30 by default; TARGET: all by default
#
# Installs cargo-fuzz if it is missing, builds all targets once (nightly, in $CARGO_TARGET_DIR or
# target/), then runs each from the committed seed corpus (fuzz/corpus/, only read: what a run
# finds goes to a scratch folder) with the limits below. Prints per target the executions and
# libFuzzer's final coverage (`cov:` edges, `ft:` features), and exits non-zero if any target
# crashed, timed out or ran out of memory, naming it and the input that did (kept, with the log,
# under $CARGO_TARGET_DIR/fuzz-artifacts/TARGET/; the binary replays it: `BINARY INPUT`).
set -euo pipefail

SECONDS_EACH="${1:-30}"
shift $(($# > 0 ? 1 : 0))
case "$SECONDS_EACH" in
    '' | *[!0-9]*) echo "fuzz: SECONDS must be a whole number, got \`$SECONDS_EACH\`" >&2; exit 2 ;;
esac

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
# Absolute before the cd below: a relative CARGO_TARGET_DIR is relative to where we were called.
TARGET_DIR="$(mkdir -p "${CARGO_TARGET_DIR:-$ROOT/target}" && cd "${CARGO_TARGET_DIR:-$ROOT/target}" && pwd)"
TOOLCHAIN="${FUZZ_TOOLCHAIN:-nightly}"
# No sanitizer by default: the code the targets reach is safe Rust (docs/FUZZING.md), so
# AddressSanitizer would find nothing a panic does not, at a fifth to a tenth of the executions.
# FUZZ_SANITIZER=address (or another of cargo fuzz's) turns one on.
SANITIZER="${FUZZ_SANITIZER:-none}"
# Per input: a unit slower than this is a hang; an input that needs more memory is a bug.
LIMITS=(-timeout=5 -rss_limit_mb=2048)

if ! cargo "+$TOOLCHAIN" --version >/dev/null 2>&1; then
    echo "fuzz: cargo-fuzz needs a nightly toolchain (\`$TOOLCHAIN\`; FUZZ_TOOLCHAIN names another)" >&2
    exit 1
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

cd "$ROOT/fuzz"
all_targets=$(cargo fuzz list)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    read -r -d '' -a targets <<<"$all_targets" || true
fi
for t in "${targets[@]}"; do
    grep -qx "$t" <<<"$all_targets" || { echo "fuzz: no target \`$t\` (have: $(echo $all_targets))" >&2; exit 2; }
done

triple="$(rustc "+$TOOLCHAIN" -vV | sed -n 's/^host: //p')"
start=$(date +%s)
echo "fuzz: building every target (cargo +$TOOLCHAIN fuzz build, sanitizer $SANITIZER, target dir $TARGET_DIR)"
cargo "+$TOOLCHAIN" fuzz build --sanitizer "$SANITIZER" --target "$triple" --target-dir "$TARGET_DIR"
echo "fuzz: built in $(($(date +%s) - start)) s"

bin="$TARGET_DIR/$triple/release"
scratch="$(mktemp -d "${TMPDIR:-/tmp}/fuzz.XXXXXX")"
trap 'rm -rf "$scratch"' EXIT
failed=()
for t in "${targets[@]}"; do
    artifacts="$TARGET_DIR/fuzz-artifacts/$t"
    mkdir -p "$scratch/$t" "$artifacts"
    log="$scratch/$t.log"
    # The first corpus folder gets what the run finds; the committed one is only read.
    t0=$(date +%s.%N)
    set +e
    "$bin/$t" "$scratch/$t" "$ROOT/fuzz/corpus/$t" -max_total_time="$SECONDS_EACH" \
        "${LIMITS[@]}" -print_final_stats=1 -artifact_prefix="$artifacts/" >"$log" 2>&1
    rc=$?
    set -e
    took=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
    cov=$(sed -nE 's/.* cov: ([0-9]+) .*/\1/p' <<<"$last")
    ft=$(sed -nE 's/.* ft: ([0-9]+) .*/\1/p' <<<"$last")
    corp=$(sed -nE 's/.* corp: ([0-9]+)\/.*/\1/p' <<<"$last")
    rate=$(awk -v n="${runs:-0}" -v s="$took" 'BEGIN { printf "%d", (s > 0 ? n / s : 0) }')
    printf 'fuzz: %-18s %10s execs in %6s s (%s/s)  cov: %-6s ft: %-6s corpus: %s\n' \
        "$t" "${runs:-?}" "$took" "$rate" "${cov:-?}" "${ft:-?}" "${corp:-?}"
    if [ "$rc" -ne 0 ]; then
        kind=$(grep -oE 'ERROR: libFuzzer: [a-z-]+( signal)?|ERROR: AddressSanitizer: [a-z-]+|panicked at [^:]+:[0-9]+:[0-9]+' "$log" | head -n 1 || true)
        artifact=$(sed -n 's/.*Test unit written to //p' "$log" | head -n 1)
        echo "fuzz: $t FAILED (exit $rc): ${kind:-see the log}" >&2
        echo "fuzz: $t input: ${artifact:-none written}" >&2
        echo "fuzz: $t replay: $bin/$t ${artifact:-INPUT}" >&2
        cp "$log" "$artifacts/$t.log"
        echo "fuzz: $t log: $artifacts/$t.log; what it said:" >&2
        # The panic (message and the frames in this project's code), or libFuzzer's own report.
        grep -E -A3 'panicked at|^==[0-9]+== ERROR|^SUMMARY' "$log" | head -n 20 >&2
        grep -E '^ +at .*/(pil|scenario|sweep|controller|shared|hil|fuzz)/' "$log" | head -n 8 >&2 || true
        failed+=("$t")
    fi
done
echo "fuzz: ${#targets[@]} targets, ${SECONDS_EACH} s each, $(($(date +%s) - start)) s in all"
if [ ${#failed[@]} -gt 0 ]; then
    echo "fuzz: FAILED: ${failed[*]}" >&2
    exit 1
fi
