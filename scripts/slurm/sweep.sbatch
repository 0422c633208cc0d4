#!/usr/bin/env bash
# One sweep as a Slurm array job: each array task runs one shard (`sim-host sweep --shard
# auto/N`: the task's id is its shard's number), and a job that waits for all of them
# (afterok: it runs only if every shard succeeded) merges the shards into the sweep's folder,
# whose sweep.csv is the one-machine sweep's byte for byte (docs/RESULTS.md, "On a cluster").
#
#   bash scripts/slurm/sweep.sbatch submit SPEC OUT SHARDS [SIM_HOST [SBATCH_FLAG...]]
#
# submits both and prints their job ids, "ARRAY_ID MERGE_ID". OUT (on a file system every node
# sees) gets shards/K/ (one shard folder each), merged/ (the sweep's folder) and logs/.
# SIM_HOST (default: this checkout's release build) must be the very same file on every node: the
# merge refuses shards of another build. SBATCH_FLAGs go to both submissions (--partition=...,
# --time=...). Slurm sends a task SIGTERM 120 s before its time limit (--signal below): it lets
# the runs under way finish, writes the runs it made as a partial shard and fails, and the merge
# never runs (its dependency can no longer be met: scancel it). Run that task again, then the
# merge:
#
#   sbatch --array=K [SBATCH_FLAG...] scripts/slurm/sweep.sbatch shard SIM_HOST SPEC OUT SHARDS
#   sbatch [SBATCH_FLAG...] scripts/slurm/sweep.sbatch merge SIM_HOST OUT
#SBATCH --job-name=tsc-sweep
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --signal=B:TERM@120
set -euo pipefail

mode=${1:-}
case "$mode" in
  submit)
    [ $# -ge 4 ] || { echo "usage: sweep.sbatch submit SPEC OUT SHARDS [SIM_HOST [SBATCH_FLAG...]]" >&2; exit 2; }
    [ -f "$2" ] || { echo "sweep.sbatch: the sweep file $2 is not a file" >&2; exit 2; }
    spec=$(readlink -f "$2")
    out=$(readlink -m "$3")
    shards=$4
    here=$(dirname "$(readlink -f "$0")")
    sim=${5:-${CARGO_TARGET_DIR:-$here/../../target}/release/sim-host}
    shift $(( $# >= 5 ? 5 : 4 ))
    case "$shards" in *[!0-9]* | "" | 0) echo "sweep.sbatch: SHARDS is a whole number from 1, not '$shards'" >&2; exit 2 ;; esac
    [ -f "$sim" ] && [ -x "$sim" ] || { echo "sweep.sbatch: $sim is not a program (build it: cargo build --release -p sim-host)" >&2; exit 2; }
    sim=$(readlink -f "$sim")
    mkdir -p "$out/logs" "$out/shards"
    array=$(sbatch --parsable "$@" --array="1-$shards" --output="$out/logs/shard-%a.out" \
        "$here/sweep.sbatch" shard "$sim" "$spec" "$out" "$shards")
    array=${array%%;*}
    merge=$(sbatch --parsable "$@" --dependency="afterok:$array" --output="$out/logs/merge.out" \
        "$here/sweep.sbatch" merge "$sim" "$out")
    echo "${array} ${merge%%;*}"
    ;;
  shard)
    sim=$2 spec=$3 out=$4 shards=$5
    echo "shard ${SLURM_ARRAY_TASK_ID}/${shards} of job ${SLURM_ARRAY_JOB_ID} on node ${SLURMD_NODENAME}"
    # `exec`: Slurm's SIGTERM reaches sim-host itself.
    exec "$sim" sweep --spec "$spec" --out "$out/shards/${SLURM_ARRAY_TASK_ID}" --shard "auto/$shards" \
        --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-figures
    ;;
  merge)
    sim=$2 out=$3
    echo "merge, job ${SLURM_JOB_ID}, on node ${SLURMD_NODENAME}"
    exec "$sim" sweep-merge "$out"/shards/* --out "$out/merged"
    ;;
  *)
    echo "usage: sweep.sbatch submit SPEC OUT SHARDS [SIM_HOST [SBATCH_FLAG...]] (or shard, merge: see its head)" >&2
    exit 2
    ;;
esac
