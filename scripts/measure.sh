#!/usr/bin/env bash
# Re-measures every figure the README quotes, on this machine, and prints them as the README's
# "Numbers" list (also written to results/numbers.md). Copy them into README.md (and the docs
# that repeat them) after any change that can move them; never edit a figure by hand.
#
#   bash scripts/measure.sh            everything (about 7 minutes; the realtime run alone is 21 s,
#                                      latency ipc 40 s, the processor-in-the-loop runs about
#                                      2.5 minutes, the runs across namespaces about a minute);
#                                      it also rewrites docs/HIL.md's wait table
#
# What each figure measures is printed beside it. Needs `bash scripts/setup.sh --tests` for the
# firmware figures and valgrind for instruction counts (skipped, and said so, when missing).
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
command -v python3 >/dev/null || { echo "measure: needs python3 (apt-get install python3)" >&2; exit 1; }
target=${CARGO_TARGET_DIR:-target}
out=results/measure
mkdir -p "$out"
cargo build --release -q -p sim-host -p latency -p multihost
bin="$target/release"

json() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2], {'d': d}))" "$@"; }
elapsed() { # runs "$@" (which must succeed), prints its wall time in s
    local t0 t1 log; log=$(mktemp); t0=$(date +%s.%N)
    "$@" >"$log" 2>&1 || { echo "measure: failed: $*" >&2; cat "$log" >&2; exit 1; }
    t1=$(date +%s.%N); rm -f "$log"
    python3 -c "print(f'{$t1 - $t0:.2f}')"
}
complete() { # the run in folder $1 ran every tick
    [ "$(json "$1/summary.json" "d['complete']")" = True ] || { echo "measure: $1 is not a complete run" >&2; exit 1; }
}

inproc=$(elapsed "$bin/sim-host" run --mode in-process --no-figures --out "$out/in-process")
figs=$(elapsed "$bin/sim-host" run --mode in-process --out "$out/in-process-figures")
lock=$(elapsed "$bin/sim-host" run --no-figures --out "$out/lockstep")
rt=$(elapsed "$bin/sim-host" run --mode realtime --no-figures --out "$out/realtime")
for d in in-process in-process-figures lockstep realtime; do complete "$out/$d"; done
s="$out/in-process/summary.json"
track20=$(json "$s" "'%.3g' % [c for c in d['checkpoints'] if abs(c['t'] - 20) < 1e-9][0]['errors']['tracking']['max']")
loop=$(json "$s" "'%.3f' % d['wall_time_s']")
lockloop=$(json "$out/lockstep/summary.json" "'%.2f' % d['wall_time_s']")
ticklock=$(json "$out/lockstep/summary.json" "'%.0f' % d['hil']['tick_round_trip']['p50_us']")
stalls=$(json "$out/realtime/summary.json" "d['hil']['host_stalls']")
lateness=$(json "$out/realtime/summary.json" "'%.0f' % d['hil']['host_lateness']['p99_us']")

"$bin/sim-host" run --mode in-process --no-figures --duration 60 --out "$out/long" >/dev/null 2>&1
complete "$out/long"
below=$(json "$out/long/summary.json" "'%.1f' % [c for c in d['convergence'] if c['threshold'] == 1e-3][0]['tracking']")

"$bin/latency" step --json "$out/step.json" >/dev/null
p50=$(json "$out/step.json" "'%.0f' % d['tail']['p50_ns']")
p99=$(json "$out/step.json" "'%.0f' % d['tail']['p99_ns']")
calls=$(json "$out/step.json" "d['tail']['calls']")

if command -v valgrind >/dev/null; then
    ir=$(bash benches/callgrind.sh f64 | sed -E 's/.*: ([0-9]+) instructions.*/\1/')
else
    ir="(valgrind not installed: not measured)"
fi

"$bin/latency" ipc --json "$out/ipc.json" >/dev/null 2>&1
row() { echo "[r for r in d['rows'] if r['wait'] == '$1'][0]"; }
hil6=$(json "$out/ipc.json" "'%.1f' % $(row spin-then-wait)['lockstep_6_agents']['tick_round_trip']['p50_us']")
hil6event=$(json "$out/ipc.json" "'%.0f' % $(row event)['lockstep_6_agents']['tick_round_trip']['p50_us']")
hil1=$(json "$out/ipc.json" "'%.1f' % $(row spin-then-wait)['lockstep_1_agent']['tick_round_trip']['p50_us']")
rawbusy=$(json "$out/ipc.json" "'%.1f' % ($(row busy)['raw_round_trip']['p50_ns'] / 1e3)")
rtevent=$(json "$out/ipc.json" "'%.0f' % $(row spin-then-wait)['realtime_event_triggered_6_agents']['input_to_output']['p50_us']")
rttime=$(json "$out/ipc.json" "'%.0f' % d['realtime_time_triggered_6_agents']['input_to_output']['p50_us']")
allocs=$(json "$out/ipc.json" "sum(h['host_allocations'] + sum(h['agent_allocations']) + sum(h['agent_transport_allocations']) for r in d['rows'] for h in [r['lockstep_1_agent'], r['lockstep_6_agents'], r['realtime_event_triggered_6_agents']])")
# docs/HIL.md's table of every wait strategy, rewritten from this run.
python3 - "$out/ipc.json" docs/HIL.md <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
raw = lambda t: [t['p50_ns'] / 1e3, t['p99_ns'] / 1e3, t['p999_ns'] / 1e3]
tail = lambda t: [t['p50_us'], t['p99_us'], t['p999_us']]
rows = ["| wait | path | p50 | p99 | p99.9 |", "|---|---|---|---|---|"]
for w, name in zip(d['event_wakeups'], ["Unix-datagram backend (no data)", "semaphore backend (a poll)"]):
    rows.append("| — | iceoryx2 event wake-up round trip, %s | %.1f | %.1f | %.1f |" % (name, *raw(w['round_trip'])))
for r in d['rows']:
    rows.append("| %s | raw transport round trip (boards, one pong process) | %.1f | %.1f | %.1f |" % (r['wait'], *raw(r['raw_round_trip'])))
    one, six = tail(r['lockstep_1_agent']['tick_round_trip']), tail(r['lockstep_6_agents']['tick_round_trip'])
    rows.append("| %s | lockstep tick, 1 agent / 6 agents | " % r['wait'] + " | ".join("%.1f / %.1f" % p for p in zip(one, six)) + " |")
    rows.append("| %s | realtime input → output, 6 agents, event-triggered | %.1f | %.1f | %.1f |" % (r['wait'], *tail(r['realtime_event_triggered_6_agents']['input_to_output'])))
rows.append("| spin-then-wait | realtime input → output, 6 agents, time-triggered | %.1f | %.1f | %.1f |" % tuple(tail(d['realtime_time_triggered_6_agents']['input_to_output'])))
text = open(sys.argv[2]).read().split("\n")
start = next(i for i, l in enumerate(text) if l.startswith("<!-- ipc-table"))
end = next(i for i in range(start + 1, len(text)) if text[i] == "")
text[start + 1:end] = rows
open(sys.argv[2], "w").write("\n".join(text))
PY

# Five runs: this VM's speed drifts by up to 1.5× over minutes, so one run says little; the median
# and the range are printed.
for i in 1 2 3 4 5; do
    "$bin/latency" scale --agents 1024 --seconds 2 --json "$out/scale-$i.json" >/dev/null
done
spread() { # the median and range of field $1 over the five runs
    python3 -c "import json,statistics,sys; v=[json.load(open(f'$out/scale-{i}.json'))[0][sys.argv[1]] for i in range(1,6)]; print(f'{statistics.median(v):.1f}× (five 2 s runs: {min(v):.2f}–{max(v):.2f}×)')" "$1"
}
rtf=$(spread real_time_factor)
rtfrec=$(spread recorded_real_time_factor)
"$bin/latency" scale --agents 10000 --seconds 0.5 --json "$out/scale10k.json" >/dev/null
rtf10k=$(json "$out/scale10k.json" "'%.2f' % d[0]['real_time_factor']")
rtf10krec=$(json "$out/scale10k.json" "'%.2f' % d[0]['recorded_real_time_factor']")

if command -v qemu-system-arm >/dev/null; then
    report=$(bash firmware/size-report.sh 2>/dev/null)
    fig() { echo "$report" | grep -E "^$1" | grep "$2" | sed -E "s/.*$2 ([0-9]+).*/\1/" | head -1; }
    lit=$(fig "literal:" "instructions per step"); chain=$(fig "chain-rule:" "instructions per step")
    stack=$(fig "literal:" "stack of one step"); state=$(fig "controller state:" "controller state:")
    flash=$(echo "$report" | grep "total: step code" | awk '{print $1}')
    fwimg=${CARGO_TARGET_DIR:-firmware/target}/thumbv7em-none-eabihf/release/pil
    pil1=$(elapsed "$bin/sim-host" run --float f32 --firmware 1 --firmware-image "$fwimg" --no-figures --out "$out/pil1")
    "$bin/sim-host" run --float f32 --firmware all --firmware-image "$fwimg" --duration 2 --no-figures --out "$out/pil6" >/dev/null 2>&1
    complete "$out/pil1"; complete "$out/pil6"
    f1="$out/pil1/summary.json"
    link1=$(json "$f1" "'%.1f ms p50, %.1f ms p99' % (d['hil']['firmware'][0]['link_round_trip']['p50_us'] / 1e3, d['hil']['firmware'][0]['link_round_trip']['p99_us'] / 1e3)")
    ins1=$(json "$f1" "d['hil']['firmware'][0]['step_instructions']['p50']")
    bytes1=$(json "$f1" "d['hil']['firmware'][0]['bytes_per_tick']['p50']")
    link6=$(json "$out/pil6/summary.json" "'%.1f' % (max(f['link_round_trip']['p50_us'] for f in d['hil']['firmware']) / 1e3)")
    fw="${lit} instructions per literal-form f32 step (${chain} chain-rule), ${stack} bytes of stack, ${state} bytes of
  controller state, ${flash} bytes of flash for the step and its math (self-test, QEMU instruction count).
  Processor in the loop (\`--float f32 --firmware 1\`, lockstep, 20 s): ${pil1} s; link round trip ${link1},
  ${bytes1} bytes per tick, the step ${ins1} instructions (p50); all six agents on firmware: link p50 up to ${link6} ms"
else
    fw="(qemu-system-arm not installed: run bash scripts/setup.sh --tests)"
fi

# Across two hosts: network namespaces made by scripts/multihost-demo.sh (root only).
tail3() { json "$1" "'p50 %.0f µs, p99 %.0f µs, p99.9 %.0f µs' % tuple(d['hil']['$2'][k] for k in ['p50_us', 'p99_us', 'p999_us'])"; }
if bash scripts/multihost-demo.sh --out "$out/mh" >"$out/mh.log" 2>&1; then
    bash scripts/multihost-demo.sh --same-host --out "$out/mh-same" >"$out/mh-same.log" 2>&1
    bash scripts/multihost-demo.sh --mode realtime --trigger event --rate 250 --duration 4 --out "$out/mh-rt" >"$out/mh-rt.log" 2>&1
    for d in mh mh-same mh-rt; do complete "$out/$d"; done
    mh="lockstep tick round trip $(tail3 "$out/mh/summary.json" tick_round_trip), the 20 s run's loop
  $(json "$out/mh/summary.json" "'%.1f' % d['wall_time_s']") s, the CSV equal to in-process (one host on the same topics, \`--same-host\`: $(tail3 "$out/mh-same/summary.json" tick_round_trip),
  $(json "$out/mh-same/summary.json" "'%.1f' % d['wall_time_s']") s); realtime at 250 Hz, event-triggered: input → output $(tail3 "$out/mh-rt/summary.json" input_to_output)"
elif [ "$?" = 77 ]; then
    mh="(not measured: network namespaces need root)"
else
    echo "measure: multihost-demo failed:" >&2; cat "$out/mh.log" >&2; exit 1
fi

machine="$(nproc) vCPU, $(awk -F': ' '/model name/ {print $2; exit}' /proc/cpuinfo), $(date -u +%Y-%m-%d)"
{
echo "Measured by \`bash scripts/measure.sh\` on: $machine"
echo
echo "- The 20 s paper run, wall time of the whole command: in-process ${inproc} s without figures,"
echo "  ${figs} s with the 8 figures; lockstep over iceoryx2 ${lock} s and realtime ${rt} s, both without figures."
echo "  The tick loop alone (summary.json \`wall_time_s\`, recording included): in-process ${loop} s, lockstep ${lockloop} s."
echo "- Paper run: largest tracking error ${track20} m at 20 s; below 1e-3 m from ${below} s (60 s run)."
echo "- One controller step (f64, 3 neighbours, bare core on recorded inputs): p50 ${p50} ns, p99 ${p99} ns"
echo "  over ${calls} timed calls; ${ir} instructions per step (valgrind)."
echo "- HIL lockstep tick, 6 agents (\`latency ipc\`, default \`--wait spin-then-wait\`): p50 ${hil6} µs (\`--wait event\`:"
echo "  ${hil6event} µs); in the 20 s run ${ticklock} µs. One agent: ${hil1} µs against a raw busy transport round trip of ${rawbusy} µs."
echo "  Realtime, six agents at 1 kHz, input → output p50: ${rtevent} µs event-triggered, ${rttime} µs time-triggered."
echo "  Allocations after start-up in every HIL process, transport included: ${allocs}."
echo "- Realtime 20 s run: host wake-up lateness p99 ${lateness} µs, ${stalls} VM stalls counted apart."
echo "- 1,024 generated agents in process, the tick shared by $(nproc) CPUs: ${rtf} real time bare, ${rtfrec} with"
echo "  recording; 10,000 agents: ${rtf10k}× and ${rtf10krec}×."
echo "- Cortex-M4F under QEMU: ${fw}"
echo "- Across two hosts (network namespaces through sim-link, \`bash scripts/multihost-demo.sh\`): ${mh}"
} | tee results/numbers.md
