#!/usr/bin/env bash
# What cutting a sweep into shards costs on one machine (docs/RESULTS.md, "On a cluster"): the
# same sweep as one `sweep`, as one shard and its merge, and as N shards run one after another
# and their merge, each ROUNDS times with the figures off and the same threads; prints the
# median and range of each's wall and CPU time, and checks every merged sweep.csv against the one-machine
# sweep's, byte for byte. --against FILE adds the one-machine sweep by another build of sim-host
# (one from before sharding, to see that sharding costs a one-machine sweep nothing), interleaved
# with this build's rounds.
#
#   bash scripts/shard-cost.sh [--spec FILE] [--shards N] [--rounds R] [--jobs J] [--sim-host FILE]
#                              [--against FILE]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
spec=$repo/scenarios/sweeps/fig5-paper-vs-baseline.toml shards=4 rounds=5 jobs=2 sim="" against=""
while [ $# -gt 0 ]; do
  case "$1" in
    --spec) spec=$2; shift 2 ;;
    --shards) shards=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --sim-host) sim=$2; shift 2 ;;
    --against) against=$2; shift 2 ;;
    *) echo "shard-cost: unknown argument '$1' (--spec, --shards, --rounds, --jobs, --sim-host, --against)" >&2; exit 2 ;;
  esac
done
# Paths given are the caller's; from here on the script works from the repository.
spec=$(readlink -m "$spec")
[ -z "$sim" ] || sim=$(readlink -m "$sim")
[ -z "$against" ] || against=$(readlink -m "$against")
cd "$repo"
if [ -z "$sim" ]; then
  cargo build --release -q -p sim-host
  sim=${CARGO_TARGET_DIR:-target}/release/sim-host
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# Wall and CPU (user + system) seconds of one way of making the sweep: the commands after its
# name, appended to $work/NAME.wall and NAME.cpu.
timed() {
  local name=$1; shift
  local TIMEFORMAT="%R %U %S" t
  t=$( { time "$@" > /dev/null 2> "$work/err"; } 2>&1 ) || { echo "shard-cost: $name failed: $*" >&2; cat "$work/err" >&2; exit 1; }
  read -r wall user sys <<< "$t"
  echo "$wall" >> "$work/$name.wall"
  awk -v u="$user" -v s="$sys" 'BEGIN { print u + s }' >> "$work/$name.cpu"
}
one() { "$sim" sweep --spec "$spec" --out "$work/one" --jobs "$jobs" --no-figures; }
other() { "$against" sweep --spec "$spec" --out "$work/other" --jobs "$jobs" --no-figures; }
# Each step's failure is returned: errexit does not reach into `timed`'s command substitution.
single() {
  "$sim" sweep --spec "$spec" --out "$work/s1-1" --jobs "$jobs" --no-figures --shard 1/1 || return
  "$sim" sweep-merge "$work/s1-1" --out "$work/m1" --no-figures
}
many() {
  local k dirs=()
  for k in $(seq "$shards"); do
    "$sim" sweep --spec "$spec" --out "$work/s$k-$shards" --jobs "$jobs" --no-figures --shard "$k/$shards" || return
    dirs+=("$work/s$k-$shards")
  done
  "$sim" sweep-merge "${dirs[@]}" --out "$work/mn" --no-figures
}
merge_only() {
  local k dirs=()
  for k in $(seq "$shards"); do dirs+=("$work/s$k-$shards"); done
  "$sim" sweep-merge "${dirs[@]}" --out "$work/mn" --no-figures --force
}
for _ in $(seq "$rounds"); do
  # Nothing of the last round left for a failed step to hide behind.
  rm -rf "$work"/one "$work"/other "$work"/s*-* "$work"/m1 "$work"/mn
  timed one one
  if [ -n "$against" ]; then
    timed other other
    cmp "$work/one/sweep.csv" "$work/other/sweep.csv"
  fi
  timed single single
  timed many many
  timed merge merge_only
  cmp "$work/one/sweep.csv" "$work/m1/sweep.csv"
  cmp "$work/one/sweep.csv" "$work/mn/sweep.csv"
done
runs=$(($(wc -l < "$work/one/sweep.csv") - 1))
stats() { sort -n "$work/$1" | awk '{v[NR]=$1} END {printf "%.2f s [%.2f, %.2f]", v[int((NR+1)/2)], v[1], v[NR]}'; }
row() { echo "| $1 | $(stats "$2.wall") | $(stats "$2.cpu") |"; }
echo "$(basename "$spec"): $runs runs, --jobs $jobs, $rounds rounds (median [min, max]), $(nproc) CPUs, $(date -u +%Y-%m-%d)"
echo
echo "| how | wall time | CPU time (user + system) |"
echo "|---|---|---|"
row "one \`sweep\`" one
[ -z "$against" ] || row "one \`sweep\` by $against" other
row "\`--shard 1/1\` and \`sweep-merge\`" single
row "$shards shards one after another and \`sweep-merge\`" many
row "of which \`sweep-merge\` of the $shards" merge
echo
echo "Every merged sweep.csv equal to the one-machine sweep's: md5 $(md5sum < "$work/one/sweep.csv" | cut -c1-32)"
