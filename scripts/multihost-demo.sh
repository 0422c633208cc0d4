#!/usr/bin/env bash
# Two test hosts on this machine, and a run across them (docs/HIL.md, "Across hosts").
#
# Host A and host B are network namespaces joined by a veth pair (10.77.0.1 and 10.77.0.2),
# each with its own /dev/shm and private folder, so iceoryx2's shared memory cannot reach from
# one to the other: only the link can. Host A runs `sim-link --listen` and the simulation host
# (`sim-host run --remote all`); host B runs `sim-link --connect` and the remote agents, each
# started with the arguments the host writes for it (`--agent-commands`). This VM's kernel has
# no netem: extra delay or loss belongs in the scenario's network emulator.
#
#   bash scripts/multihost-demo.sh [--mode lockstep|realtime] [--duration S] [--out DIR]
#                                  [--rate HZ] [--trigger time|event] [--neighbours host|peer]
#                                  [--remote AGENTS] [--scenario FILE] [--kill-agent N]
#                                  [--kill-link] [--cut] [--kill-host] [--at S] [--same-host]
#
# --remote AGENTS (default all): the agents on host B; the others are the host's own, spawned on
# host A. --neighbours peer (realtime): the agents send their samples to each other themselves,
# so with agents on both hosts their samples cross the link agent to agent.
#
# --same-host runs the same processes on one host, without namespaces or links (the agents
# reach the host's topics in its own shared memory): the figure to set beside the two hosts'.
#
# --scenario FILE: the host, the agents and the in-process reference run it (its network
# emulator is where extra delay, loss or jitter go: this VM's kernel has no netem).
#
# --kill-agent N / --kill-link / --cut (the veth pair goes down) / --kill-host (SIGKILL of the
# simulation host) happen --at S seconds (default 3) after the agents start. Exit 0 only when
# the run completed (with --kill-host: when every agent on host B stopped by itself within
# STOP_BOUND s of the host's death; with --kill-link and --cut, of the cut: they stop once the
# host has been silent for hil::link::REMOTE_HOST_SILENCE) and, in lockstep with nothing
# killed, its timeseries.csv equals the in-process run's byte for byte; the agents' stop is
# printed as "agents on host B stopped S s after the fault". Exit 77 (and say why) where network
# namespaces cannot be made (not root). Needs root, iproute2 and util-linux.
set -euo pipefail

mode=lockstep duration="" out="" kill_agent="" kill_link=0 cut=0 kill_host=0 at=3 rate="" trigger=time
same_host=0 neighbours=host remote=all scenario=()
# How long after a fault that silences the host the agents on host B may take to stop, s
# (hil::link::REMOTE_HOST_SILENCE, 5 s, plus the VM's pauses).
STOP_BOUND=15
while [ $# -gt 0 ]; do
  case "$1" in
    --mode) mode="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --out) out="$(realpath -m "$2")"; shift 2 ;;
    --kill-agent) kill_agent="$2"; shift 2 ;;
    --kill-link) kill_link=1; shift ;;
    --cut) cut=1; shift ;;
    --kill-host) kill_host=1; shift ;;
    --scenario)
      [ -f "$2" ] || { echo "multihost-demo: --scenario $2: no such file" >&2; exit 2; }
      scenario=(--scenario "$(realpath "$2")"); shift 2 ;;
    --at) at="$2"; shift 2 ;;
    --rate) rate="$2"; shift 2 ;;
    --trigger) trigger="$2"; shift 2 ;;
    --neighbours) neighbours="$2"; shift 2 ;;
    --remote) remote="$2"; shift 2 ;;
    --same-host) same_host=1; shift ;;
    *) echo "multihost-demo: unknown argument $1" >&2; exit 2 ;;
  esac
done
# Paths given are the caller's; everything else is the repository's.
cd "$(dirname "$0")/.."
case "$mode" in lockstep|realtime) ;; *) echo "multihost-demo: --mode lockstep or realtime, not $mode" >&2; exit 2 ;; esac
case "$neighbours" in host|peer) ;; *) echo "multihost-demo: --neighbours host or peer, not $neighbours" >&2; exit 2 ;; esac
if [ "$neighbours" = peer ] && [ "$mode" != realtime ]; then
  echo "multihost-demo: --neighbours peer needs --mode realtime" >&2; exit 2
fi

target="${CARGO_TARGET_DIR:-target}"
sim_host="${SIM_HOST:-$target/release/sim-host}"
sim_link="${SIM_LINK:-$target/release/sim-link}"
if [ ! -x "$sim_host" ] || { [ "$same_host" = 0 ] && [ ! -x "$sim_link" ]; }; then
  cargo build --release -p sim-host -p multihost
fi

tag=$$
ns_a="tscA$tag" ns_b="tscB$tag" veth_a="tvA$tag" veth_b="tvB$tag"
work="$(mktemp -d "${TMPDIR:-/tmp}/multihost.XXXXXX")"
out="${out:-$work/out}"
run="mh-$tag" token=$((RANDOM * 32768 + RANDOM))

cleanup() {
  # The demo's own children first (with --same-host they are all there is), then whatever
  # is left in the namespaces.
  for pid in $(jobs -p); do pkill -9 -P "$pid" 2>/dev/null || true; kill -9 "$pid" 2>/dev/null || true; done
  for ns in "$ns_a" "$ns_b"; do
    for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -9 "$pid" 2>/dev/null || true; done
    ip netns del "$ns" 2>/dev/null || true
  done
  rm -rf "$work/A" "$work/B" "$work/ref"
  [ "$out" = "$work/out" ] || rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 143' TERM
trap 'exit 130' INT
trap 'exit 129' HUP

mkdir -p "$work/A/xdg" "$work/B/xdg"
chmod 700 "$work/A/xdg" "$work/B/xdg"
if [ "$same_host" = 1 ]; then
  # One host: one private folder, this machine's /dev/shm, no link.
  side() { shift 2; env XDG_RUNTIME_DIR="$work/A/xdg" "$@"; }
  sim_link=true
  # No link to kill or cut; a killed host's files would stay in this machine's /dev/shm.
  if [ "$cut" = 1 ] || [ "$kill_link" = 1 ] || [ "$kill_host" = 1 ]; then
    echo "multihost-demo: --cut, --kill-link and --kill-host need two hosts" >&2; exit 2
  fi
elif ! err=$(ip netns add "$ns_a" 2>&1); then
  echo "multihost-demo: skipped: cannot create network namespaces here ($err); run as root" >&2
  exit 77
else
  ip netns add "$ns_b"
  ip link add "$veth_a" type veth peer name "$veth_b"
  ip link set "$veth_a" netns "$ns_a"
  ip link set "$veth_b" netns "$ns_b"
  ip -n "$ns_a" addr add 10.77.0.1/24 dev "$veth_a"
  ip -n "$ns_b" addr add 10.77.0.2/24 dev "$veth_b"
  for ns in "$ns_a" "$ns_b"; do ip -n "$ns" link set lo up; done
  ip -n "$ns_a" link set "$veth_a" up
  ip -n "$ns_b" link set "$veth_b" up

  # One side: its own /dev/shm (a tmpfs in its own mount namespace) and private folder, then
  # the given commands, all in that one mount namespace.
  side() {
    local ns="$1" name="$2"; shift 2
    ip netns exec "$ns" unshare --mount --propagation private \
      env XDG_RUNTIME_DIR="$work/$name/xdg" bash -c 'mount -t tmpfs -o mode=1777 tmpfs /dev/shm && exec "$@"' side "$@"
  }
fi
dur=() host_rt=()
[ -n "$duration" ] && dur=(--duration "$duration")
if [ "$mode" = realtime ]; then
  host_rt=(--trigger "$trigger" --neighbours "$neighbours")
  [ -z "$rate" ] || host_rt+=(--rate "$rate")
fi
# Microseconds of the wall clock (the same in both namespaces).
now_us() { echo "${EPOCHREALTIME//[!0-9]/}"; }

# Host A: the link and the simulation host.
side "$ns_a" A bash -c '
  work="$3"
  "$1" --run "$2" --listen tcp/10.77.0.1:7447 >"$work/A/link.log" 2>&1 &
  shift 3
  "$@" &
  echo $! >"$work/A/host.pid"
  wait $!
' a "$sim_link" "$run" "$work" \
  "$sim_host" run --mode "$mode" --remote "$remote" --run-name "$run" --token "$token" \
  --agent-commands "$work/agents" \
  ${scenario[@]+"${scenario[@]}"} ${dur[@]+"${dur[@]}"} ${host_rt[@]+"${host_rt[@]}"} --no-figures \
  --out "$out" >"$work/A/host.log" 2>&1 &
host_pid=$!

# Host B: the link and the agents, each started with the arguments the host wrote for it
# (`--agent-commands`: its list of agents comes last, once every agent's file is there).
side "$ns_b" B bash -c '
  link="$1" run="$2" work="$3" host="$4"
  "$link" --run "$run" --connect tcp/10.77.0.1:7447 >"$work/B/link.log" 2>&1 &
  echo $! >"$work/B/link.pid"
  link_pid=$! agents=()
  for _ in $(seq 600); do [ -e "$work/agents/agents" ] && break; sleep 0.05; done
  [ -e "$work/agents/agents" ] || { echo "no agent commands from the host in 30 s" >"$work/B/agents.log"; exit 1; }
  while read -r i; do
    mapfile -d "" args <"$work/agents/agent$i.args"
    "$host" "${args[@]}" >"$work/B/agent$i.log" 2>&1 &
    echo $! >"$work/B/agent$i.pid"
    agents+=($!)
  done <"$work/agents/agents"
  # The agents end with the run (or fail on their own); the link may never have seen one.
  wait "${agents[@]}" || true
  # Written whole, then renamed: a reader never sees it half made.
  echo "${EPOCHREALTIME//[!0-9]/}" >"$work/B/agents.done.part" && mv "$work/B/agents.done.part" "$work/B/agents.done"
  sleep 3
  kill "$link_pid" 2>/dev/null || true
  wait "$link_pid" 2>/dev/null || true
' b "$sim_link" "$run" "$work" "$sim_host" &
agents_pid=$!

silenced=$((kill_link + cut + kill_host))
if [ -n "$kill_agent" ] || [ "$silenced" != 0 ]; then
  sleep "$at"
  # A run that ended before its fault shows nothing of it.
  kill -0 "$host_pid" 2>/dev/null || { echo "multihost-demo: the run ended before the fault at $at s: give a longer --duration" >&2; exit 1; }
  if [ -n "$kill_agent" ]; then
    echo "multihost-demo: SIGKILL agent $kill_agent on host B" >&2
    kill -9 "$(cat "$work/B/agent$kill_agent.pid")" || true
  fi
  if [ "$kill_link" = 1 ]; then
    echo "multihost-demo: SIGKILL the link on host B" >&2
    kill -9 "$(cat "$work/B/link.pid")" || true
  fi
  if [ "$cut" = 1 ]; then
    echo "multihost-demo: the network between the hosts goes down" >&2
    ip -n "$ns_b" link set "$veth_b" down
  fi
  if [ "$kill_host" = 1 ]; then
    echo "multihost-demo: SIGKILL the simulation host on host A" >&2
    kill -9 "$(cat "$work/A/host.pid")" || true
  fi
  fault_at=$(now_us)
fi

where="across the two hosts"
[ "$same_host" = 0 ] || where="on one host, on topics"
status=0
wait "$host_pid" || status=$?
if [ "$silenced" != 0 ]; then
  # The agents must stop by themselves; past the bound the demo fails (and its trap kills them).
  deadline=$((fault_at + STOP_BOUND * 1000000))
  while [ ! -e "$work/B/agents.done" ] && [ "$(now_us)" -lt "$deadline" ]; do
    sleep 0.1
  done
  stopped="" stopped_us=-1
  if [ -e "$work/B/agents.done" ]; then
    stopped_us=$(( $(cat "$work/B/agents.done") - fault_at ))
    cs=$(( (stopped_us + 5000) / 10000 ))
    stopped=$(printf '%d.%02d' $((cs / 100)) $((cs % 100)))
  fi
  if [ -z "$stopped" ] || [ "$stopped_us" -lt 0 ] || [ "$stopped_us" -gt $((STOP_BOUND * 1000000)) ]; then
    echo "multihost-demo: the agents on host B did not stop within $STOP_BOUND s of the fault (${stopped:-still running})" >&2
    exit 1
  fi
  echo "multihost-demo: agents on host B stopped $stopped s after the fault"
fi
wait "$agents_pid" || true
for f in A/host.log A/link.log B/link.log; do
  echo "--- host ${f%%/*}: $(basename "$f")" >&2
  tail -n 12 "$work/$f" >&2 || true
done
if [ "$kill_host" = 1 ]; then
  # SIGKILL: 137 is the host's expected end; anything else means it ended before the kill.
  [ "$status" = 137 ] || { echo "multihost-demo: the host exited with $status before it was killed" >&2; exit 1; }
elif [ "$status" != 0 ]; then
  echo "multihost-demo: the host exited with $status" >&2
  exit 1
fi
if [ "$mode" = lockstep ] && [ -z "$kill_agent" ] && [ "$silenced" = 0 ]; then
  "$sim_host" run --mode in-process ${scenario[@]+"${scenario[@]}"} ${dur[@]+"${dur[@]}"} --no-figures --out "$work/ref" >/dev/null
  if cmp -s "$out/timeseries.csv" "$work/ref/timeseries.csv"; then
    echo "multihost-demo: lockstep $where equals the in-process run byte for byte ($(md5sum <"$out/timeseries.csv" | cut -c1-32))"
  else
    echo "multihost-demo: lockstep $where DIFFERS from the in-process run" >&2
    exit 1
  fi
fi
echo "multihost-demo: outputs in $out"
