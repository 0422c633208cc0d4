#!/usr/bin/env bash
# A real Slurm on this machine: munge, a controller (slurmctld) and two compute daemons (slurmd),
# each daemon on a test host of its own (the network namespaces of scripts/netns.sh, 10.77.0.1
# and 10.77.0.2; Debian's Slurm is built without --enable-multiple-slurmd, so two daemons on one
# host cannot be told apart). It submits a shipped sweep as an array job with its dependent merge
# (scripts/slurm/sweep.sbatch), waits, and exits 0 only when the merged sweep.csv (and the
# figures) equal the one-machine sweep's byte for byte and the shards ran on both hosts. It
# removes everything it started whatever happens: daemons, hosts, its folder (packages it
# installed stay installed).
#
#   bash scripts/slurm-demo.sh [--spec FILE] [--shards N] [--sim-host FILE] [--keep DIR]
#
# --keep DIR copies the run (shards, merged folder, logs, the daemons' logs) there before the
# clean-up. Exit 77, with the reason, where Slurm cannot run (not root, no namespaces, no
# packages); 1 when it ran and something was not as it should be.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)

spec=$repo/scenarios/sweeps/fig5-paper-vs-baseline.toml shards=4 sim="" keep=""
while [ $# -gt 0 ]; do
  case "$1" in
    --spec) spec=$2; shift 2 ;;
    --shards) shards=$2; shift 2 ;;
    --sim-host) sim=$2; shift 2 ;;
    --keep) keep=$2; shift 2 ;;
    *) echo "slurm-demo: unknown argument '$1' (--spec, --shards, --sim-host, --keep)" >&2; exit 2 ;;
  esac
done
# Paths given are the caller's; from here on the script works from the repository.
spec=$(readlink -m "$spec")
[ -z "$sim" ] || sim=$(readlink -m "$sim")
[ -z "$keep" ] || keep=$(readlink -m "$keep")
cd "$repo"
say() { echo "slurm-demo: $*" >&2; }
cannot() { say "cannot run Slurm here: $*"; exit 77; }

[ "$(id -u)" = 0 ] || cannot "needs root (munge and the Slurm daemons run as root, the compute daemons in network namespaces)"
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  command -v apt-get >/dev/null || cannot "no slurmctld, slurmd or munged, and no apt-get to install slurm-wlm and munge"
  say "installing slurm-wlm and munge (Debian)"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge; } \
    || cannot "apt-get could not install slurm-wlm and munge"
fi
if [ -z "$sim" ]; then
  cargo build --release -q -p sim-host
  sim=${CARGO_TARGET_DIR:-target}/release/sim-host
fi
[ -x "$sim" ] || { say "$sim is not a program"; exit 2; }
[ -f "$spec" ] || { say "$spec is not a sweep file"; exit 2; }

work=$(mktemp -d /tmp/tsc-slurm.XXXXXX)
chmod 755 "$work"
tag="sl$$"
netns=false
cleanup() {
  local rc=$?
  set +e
  trap '' INT TERM
  if [ -n "$keep" ]; then
    mkdir -p "$keep" && cp -r "$work/run" "$work"/*.log "$work/slurm.conf" "$keep/" 2>/dev/null
  fi
  # The namespaces' processes (slurmctld, both slurmd, any slurmstepd and job) are killed with
  # them; munged runs here.
  $netns && bash scripts/netns.sh down "$tag"
  [ -f "$work/munged.pid" ] && kill "$(cat "$work/munged.pid")" 2>/dev/null
  # Gone before their folder goes (a killed job may still be writing into it).
  for _ in $(seq 50); do
    pgrep -f "$work" > /dev/null || break
    sleep 0.1
  done
  rm -rf "$work"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# munge on a socket of its own, with a fresh key: nothing of a system munge is used or touched.
head -c 1024 /dev/urandom > "$work/munge.key"
chmod 400 "$work/munge.key"
munged --key-file="$work/munge.key" --socket="$work/munge.sock" --pid-file="$work/munged.pid" \
  --log-file="$work/munged.log" --seed-file="$work/munged.seed" --force \
  || cannot "munged would not start: $(tail -n 3 "$work/munged.log" 2>/dev/null)"

rc=0
# Taken down whatever `up` got to.
netns=true
bash scripts/netns.sh up "$tag" || rc=$?
[ "$rc" = 0 ] || { [ "$rc" = 77 ] && cannot "no network namespaces for the compute hosts"; exit "$rc"; }
on() { local host=$1; shift; SLURM_CONF="$work/slurm.conf" bash scripts/netns.sh exec "$tag" "$host" "$@"; }

host=$(hostname)
cat > "$work/slurm.conf" <<CONF
ClusterName=tscdemo
SlurmctldHost=$host(10.77.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge.sock
CredType=cred/munge
StateSaveLocation=$work/ctld
SlurmdSpoolDir=$work/spool/%n
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd-%n.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd-%n.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
SlurmdParameters=config_overrides
MinJobAge=3600
# One CPU each: the array's tasks spread over both hosts.
NodeName=tsca NodeHostname=$host NodeAddr=10.77.0.1 CPUs=1 State=UNKNOWN
NodeName=tscb NodeHostname=$host NodeAddr=10.77.0.2 CPUs=1 State=UNKNOWN
PartitionName=demo Nodes=tsca,tscb Default=YES MaxTime=INFINITE State=UP
CONF
mkdir -p "$work/ctld" "$work/spool"

on A slurmctld -c -f "$work/slurm.conf" || cannot "slurmctld would not start: $(tail -n 5 "$work/slurmctld.log" 2>/dev/null)"
on A slurmd -N tsca -f "$work/slurm.conf" || cannot "slurmd (tsca) would not start: $(tail -n 5 "$work/slurmd-tsca.log" 2>/dev/null)"
on B slurmd -N tscb -f "$work/slurm.conf" || cannot "slurmd (tscb) would not start: $(tail -n 5 "$work/slurmd-tscb.log" 2>/dev/null)"
for _ in $(seq 60); do
  idle=$(on A sinfo -h -N -t idle -o %N 2>/dev/null | sort -u | tr '\n' ' ') || true
  [ "$idle" = "tsca tscb " ] && break
  sleep 1
done
[ "$idle" = "tsca tscb " ] || { say "the compute daemons did not come up (idle: '$idle')"; on A sinfo -N -l >&2; tail -n 20 "$work"/slurm*.log >&2; exit 1; }
say "Slurm $(on A sinfo -V | cut -d' ' -f2) up: controller on 10.77.0.1, compute nodes tsca (10.77.0.1) and tscb (10.77.0.2)"

# The one-machine sweep, to compare with.
"$sim" sweep --spec "$spec" --out "$work/one" --jobs 2

ids=$(on A bash scripts/slurm/sweep.sbatch submit "$spec" "$work/run" "$shards" "$sim")
read -r array merge <<< "$ids"
say "submitted array job $array (shards 1-$shards) and merge job $merge (afterok:$array)"
state=""
for _ in $(seq 600); do
  job=$(on A scontrol show job "$merge" -o 2>/dev/null) || true
  state=$(sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' <<< "$job")
  reason=$(sed -n 's/.* Reason=\([^ ]*\).*/\1/p' <<< "$job")
  case "$state" in COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY) break ;; esac
  [ "$reason" = DependencyNeverSatisfied ] && break
  sleep 1
done
echo "shard  task  node  state"
{ on A scontrol show job "$array" -o || true; } | { grep ArrayTaskId || true; } \
  | sed -n 's/.*ArrayTaskId=\([0-9]*\).*JobState=\([A-Z_]*\).* BatchHost=\([^ ]*\).*/\1 \3 \2/p' \
  | sort -n | while read -r k node st; do echo "$k/$shards  ${array}_$k  $node  $st"; done | tee "$work/hosts.txt"
if [ "$state" != COMPLETED ]; then
  say "the merge job $merge ended $state ${reason:+($reason)}"
  tail -n 20 "$work"/run/logs/*.out >&2
  exit 1
fi
hosts=$(awk '{print $3}' "$work/hosts.txt" | sort -u | wc -l)
cat "$work/run/logs/merge.out"
md5sum "$work/one/sweep.csv" "$work/run/merged/sweep.csv"
cmp "$work/one/sweep.csv" "$work/run/merged/sweep.csv" || { say "the merged sweep.csv differs from the one-machine sweep's"; exit 1; }
for f in "$work"/one/figures/*.png; do
  cmp "$f" "$work/run/merged/figures/$(basename "$f")" || { say "figure $(basename "$f") differs"; exit 1; }
done
[ "$hosts" -ge 2 ] || { say "the shards ran on $hosts host(s), not on both"; exit 1; }
say "the merged sweep.csv is the one-machine sweep's byte for byte (and so are the figures); shards ran on $hosts hosts"
