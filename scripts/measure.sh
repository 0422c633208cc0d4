#!/usr/bin/env bash
# Re-measures every figure the README quotes, on this machine, and prints them as the README's
# "Numbers" list (also written to results/numbers.md). Copy them into README.md (and the docs
# that repeat them) after any change that can move them; never edit a figure by hand.
#
#   bash scripts/measure.sh            everything (about 8 minutes; the realtime runs are 21 s each,
#                                      latency ipc 40 s, the processor-in-the-loop runs about
#                                      2.5 minutes, the runs across namespaces about a minute);
#                                      it also rewrites docs/HIL.md's wait table
#
# What each figure measures is printed beside it. Needs `bash scripts/setup.sh --tests` for the
# firmware figures and valgrind for instruction counts (skipped, and said so, when missing). The
# figures are picked and formatted by `latency numbers` (benches/latency/src/numbers.rs).
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
target=${CARGO_TARGET_DIR:-target}
out=results/measure
mkdir -p "$out"
# With the recording (feature `recording`): its runs below need it; the others do not use it.
cargo build --release -q -p sim-host -p latency -p multihost -p pil-host --features sim-host/recording
bin="$target/release"
# What this script times or counts itself, for `latency numbers` (key=value); every other figure
# it reads, typed, from the runs' own JSON.
facts="$out/facts.txt"
: >"$facts"
fact() { echo "$1=$2" >>"$facts"; }
elapsed() { # runs "${@:2}" (which must succeed) and records its wall time in s as fact $1
    local key=$1 t0 t1 log cs; shift; log=$(mktemp); t0=${EPOCHREALTIME//[!0-9]/}
    "$@" >"$log" 2>&1 || { echo "measure: failed: $*" >&2; cat "$log" >&2; exit 1; }
    t1=${EPOCHREALTIME//[!0-9]/}; rm -f "$log"
    cs=$(( (t1 - t0 + 5000) / 10000 ))
    fact "$key" "$(printf '%d.%02d' $((cs / 100)) $((cs % 100)))"
}

fact machine "$(nproc) vCPU, $(awk -F': ' '/model name/ {print $2; exit}' /proc/cpuinfo), $(date -u +%Y-%m-%d)"
fact cpus "$(nproc)"
elapsed inproc_s "$bin/sim-host" run --mode in-process --no-figures --out "$out/in-process"
elapsed figures_s "$bin/sim-host" run --mode in-process --out "$out/in-process-figures"
elapsed lockstep_s "$bin/sim-host" run --no-figures --out "$out/lockstep"
elapsed realtime_s "$bin/sim-host" run --mode realtime --no-figures --out "$out/realtime"
"$bin/sim-host" run --mode in-process --no-figures --duration 60 --out "$out/long" >/dev/null 2>&1
# The recording: the paper run into an MCAP file; a realtime run watched by a Foxglove client on
# every channel, and one whose viewer never reads (both with the file too), beside the plain
# realtime run above. The clients are the tests' (bash scripts/setup.sh --tests makes .venv).
rm -f "$out/paper.mcap" "$out/realtime-viewer.mcap" "$out/realtime-stalled.mcap"
elapsed mcap_s "$bin/sim-host" run --mode in-process --no-figures --mcap "$out/paper.mcap" --out "$out/in-process-mcap"
watched() { # a realtime run into $out/$1 with the client "${@:2}" connected for all of it
    local name=$1 log url; shift; log="$out/$name.log"
    rm -f "$out/$name.mcap"
    "$bin/sim-host" run --mode realtime --no-figures --foxglove 127.0.0.1:0 --mcap "$out/$name.mcap" \
        --out "$out/$name" >"$log" 2>&1 &
    local pid=$!
    for _ in $(seq 200); do url=$(grep -o 'ws://[0-9.:]*' "$log" || true); [ -n "$url" ] && break; sleep 0.1; done
    [ -n "$url" ] || { echo "measure: $name: the run never served:" >&2; cat "$log" >&2; exit 1; }
    .venv/bin/python sim-host/tests/clients/foxglove_client.py "$@" "$url" 25 >/dev/null
    wait "$pid" || { echo "measure: $name failed:" >&2; cat "$log" >&2; exit 1; }
}
if [ -x .venv/bin/python ]; then
    watched realtime-viewer
    watched realtime-stalled --stall
else
    fact viewer_missing "(not measured: .venv missing, run bash scripts/setup.sh --tests)"
fi
"$bin/latency" step --json "$out/step.json" >/dev/null

if command -v valgrind >/dev/null; then
    fact instructions "$(bash benches/callgrind.sh f64 | sed -E 's/.*: ([0-9]+) instructions.*/\1/')"
else
    fact instructions "(valgrind not installed: not measured)"
fi

"$bin/latency" ipc --json "$out/ipc.json" >/dev/null 2>&1

# Five runs: this VM's speed drifts by up to 1.5× over minutes, so one run says little; the median
# and the range are reported.
for i in 1 2 3 4 5; do
    "$bin/latency" scale --agents 1024 --seconds 2 --json "$out/scale-$i.json" >/dev/null
done
"$bin/latency" scale --agents 10000 --seconds 0.5 --json "$out/scale10k.json" >/dev/null

if command -v qemu-system-arm >/dev/null; then
    # Every board's self-test (scripts/ports.sh's measurements, without rewriting the docs).
    "$bin/ports" --json "$out/ports.json" >"$out/ports.log" 2>&1 ||
        { echo "measure: ports failed:" >&2; cat "$out/ports.log" >&2; exit 1; }
    fwimg=${CARGO_TARGET_DIR:-firmware/target}/thumbv7em-none-eabihf/release/pil
    elapsed pil1_s "$bin/sim-host" run --float f32 --firmware 1 --firmware-image "$fwimg" --no-figures --out "$out/pil1"
    "$bin/sim-host" run --float f32 --firmware all --firmware-image "$fwimg" --duration 2 --no-figures --out "$out/pil6" >/dev/null 2>&1
else
    fact firmware_missing "(qemu-system-arm not installed: run bash scripts/setup.sh --tests)"
fi

# Across two hosts: network namespaces made by multihost-demo (scripts/multihost-demo.sh; root only).
rm -rf "$out/mh" "$out/mh-same" "$out/mh-rt"
if bash scripts/multihost-demo.sh --out "$out/mh" >"$out/mh.log" 2>&1; then
    bash scripts/multihost-demo.sh --same-host --out "$out/mh-same" >"$out/mh-same.log" 2>&1
    bash scripts/multihost-demo.sh --mode realtime --trigger event --rate 250 --duration 4 --out "$out/mh-rt" >"$out/mh-rt.log" 2>&1
elif [ "$?" = 77 ]; then
    fact multihost_missing "(not measured: network namespaces need root)"
else
    echo "measure: multihost-demo failed:" >&2; cat "$out/mh.log" >&2; exit 1
fi

# The list (every run checked complete) and docs/HIL.md's wait table, from the runs' JSON.
"$bin/latency" numbers --dir "$out" --hil-doc docs/HIL.md | tee results/numbers.md
