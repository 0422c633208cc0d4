#!/usr/bin/env bash
# The loom models of the lock-free code (docs/DESIGN.md, "Verification"): `sim::team`'s
# hand-over, `shm::wake`'s doorbells and the recording's queue (`spsc`), the real code built on
# loom's primitives (sync-shim, feature `loom`).
#
#   bash scripts/loom.sh             run the models; exits non-zero if one fails
#   bash scripts/loom.sh --mutants   plant each bug of MUTANTS below, one at a time, in a copy of
#                                    the tree, and exit non-zero unless the models catch every one
#
# LOOM_MAX_PREEMPTIONS raises the models' preemption bound (2: sync_shim::PREEMPTIONS).
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
# Absolute before any cd: a relative CARGO_TARGET_DIR is relative to where we were called.
TARGET_DIR="$(mkdir -p "${CARGO_TARGET_DIR:-$ROOT/target}" && cd "${CARGO_TARGET_DIR:-$ROOT/target}" && pwd)"
export CARGO_TARGET_DIR="$TARGET_DIR"
MODELS=(cargo test --release -p sim -p shm -p spsc --features sim/loom,shm/loom,spsc/loom --lib model)

# Each mutant: FILE, the exact text it replaces (once), what replaces it, and what it breaks.
# The text must be found exactly once: a mutant that no longer applies fails the check.
MUTANTS=(
    "sim/src/team.rs|let g = s.generation.load(Ordering::Acquire);|let g = s.generation.load(Ordering::Relaxed);|the worker's look at the generation relaxed: the job pointer is read unordered"
    "sim/src/team.rs|s.generation.fetch_add(1, Ordering::Release);|s.generation.fetch_add(1, Ordering::Relaxed);|the caller's bump of the generation relaxed: the job pointer is published unordered"
    "sim/src/team.rs|s.done.fetch_add(1, Ordering::Release);|s.done.fetch_add(1, Ordering::Relaxed);|the worker's done count relaxed: the caller reads results unordered"
    "sim/src/team.rs|while s.done.load(Ordering::Acquire) <|while s.done.load(Ordering::Relaxed) <|the caller's look at the done count relaxed: results read unordered"
    "shm/src/wake.rs|// Pairs with the waiter's fence: either it sees the new count, or this sees it asleep.
        fence(Ordering::SeqCst);||the ringer's fence dropped: a ring is lost to a waiter going to sleep"
    "shm/src/wake.rs|// Pairs with the ringer's fence (above).
            fence(Ordering::SeqCst);||the waiter's fence dropped: a ring is lost to a waiter going to sleep"
    "shm/src/wake.rs|let c = self.count.load(Ordering::Acquire);|let c = self.count.load(Ordering::Relaxed);|the waiter's look at the count relaxed: what the ringer wrote is read unordered"
    "spsc/src/lib.rs|let head = r.head.load(Ordering::Acquire);|let head = r.head.load(Ordering::Relaxed);|the producer's look at head relaxed: a slot is written while it is still being read"
    "spsc/src/lib.rs|r.tail.store(tail + 1, Ordering::Release);|r.tail.store(tail + 1, Ordering::Relaxed);|the producer's publish relaxed: a slot is read before its write"
    "spsc/src/lib.rs|let tail = r.tail.load(Ordering::Acquire);|let tail = r.tail.load(Ordering::Relaxed);|the consumer's look at tail relaxed: a slot is read unordered with its write"
    "spsc/src/lib.rs|r.head.store(head + 1, Ordering::Release);|r.head.store(head + 1, Ordering::Relaxed);|the consumer's release of a slot relaxed: the producer overwrites it unordered with the read"
    "spsc/src/lib.rs|if tail - head == r.slots.len() {|if tail - head > r.slots.len() {|the full check off by one: an unread slot is overwritten"
    "spsc/src/lib.rs|let closed = r.closed.load(Ordering::Acquire);|let closed = r.closed.load(Ordering::Relaxed);|the consumer's look at the close relaxed: the last records are missed"
    "spsc/src/lib.rs|self.ring.closed.store(true, Ordering::Release);|self.ring.closed.store(true, Ordering::Relaxed);|the producer's close relaxed: the last records are missed"
)

if [ "${1:-}" != "--mutants" ]; then
    cd "$ROOT"
    exec "${MODELS[@]}"
fi

# A copy of the tree as it is (tracked and new files), so that a planted bug never touches the
# user's, built in a target folder of its own: cargo names a workspace crate's build by its name,
# version and features, not its folder, so in the user's target folder the copy's builds (a
# planted bug's among them) would stand in for the tree's own.
COPY="$TARGET_DIR/loom-mutants/tree"
export CARGO_TARGET_DIR="$TARGET_DIR/loom-mutants/target"
rm -rf "$COPY" && mkdir -p "$COPY"
(cd "$ROOT" && git ls-files -z --cached --others --exclude-standard | xargs -0 tar -cf - --no-recursion) \
    | tar -xf - -C "$COPY"
LOG="$TARGET_DIR/loom-mutants"
cd "$COPY"
echo "loom: the models on the unchanged copy"
if ! "${MODELS[@]}" >"$LOG/unchanged.log" 2>&1; then
    echo "loom: the models fail without a planted bug ($LOG/unchanged.log):" >&2
    tail -n 40 "$LOG/unchanged.log" >&2
    exit 1
fi
missed=0
for i in "${!MUTANTS[@]}"; do
    IFS='|' read -r -d '' file from to what <<<"${MUTANTS[$i]}" || true
    what="${what%$'\n'}"
    cp "$file" "$file.orig"
    FROM="$from" TO="$to" perl -0pi -e '
        my $n = () = /\Q$ENV{FROM}\E/g;
        die "found $n times, not once\n" unless $n == 1;
        s/\Q$ENV{FROM}\E/$ENV{TO}/;
    ' "$file" || { echo "loom: mutant $i ($file) no longer applies: $what" >&2; exit 1; }
    log="$LOG/mutant-$i.log"
    # Only the models of the crate it is planted in: a finding elsewhere would not be its.
    crate="${file%%/*}"
    if cargo test --release -p "$crate" --features "$crate/loom" --lib model >"$log" 2>&1; then
        echo "loom: MISSED mutant $i ($file): $what" >&2
        missed=$((missed + 1))
    elif grep -q -e "Causality violation" -e "deadlock; threads" -e "model invariant broken" "$log"; then
        echo "loom: caught mutant $i ($file): $what: $(grep -m1 -o -e 'Causality violation[^.]*' -e 'deadlock' -e 'model invariant broken[^"]*' "$log")"
    else
        echo "loom: mutant $i ($file) failed otherwise than by a model's finding ($log):" >&2
        tail -n 30 "$log" >&2
        exit 1
    fi
    mv "$file.orig" "$file"
    # Newer than the mutant's build, so that cargo builds the restored file again.
    touch "$file"
done
if [ "$missed" -gt 0 ]; then
    echo "loom: $missed of ${#MUTANTS[@]} planted bugs missed" >&2
    exit 1
fi
echo "loom: every one of the ${#MUTANTS[@]} planted bugs caught"
