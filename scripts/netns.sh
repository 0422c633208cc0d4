#!/usr/bin/env bash
# Two test hosts on this machine, the namespace plumbing of the across-hosts demo
# (`multihost-demo`, multihost/src/demo.rs, which embeds this file): host A and host B are
# network namespaces joined by a veth pair (10.77.0.1 and 10.77.0.2), each with its own mount
# namespace whose /dev/shm is its own tmpfs, so iceoryx2's shared memory cannot reach from one
# to the other: only the link can. No orchestration here: the demo starts, kills and times.
#
#   netns.sh up TAG            make both hosts (exit 77, and why, where namespaces cannot be made)
#   netns.sh exec TAG A|B CMD  run CMD on that host, in this working folder (exec: CMD keeps this process's pid)
#   netns.sh cut TAG           the network between the hosts goes down
#   netns.sh down TAG          kill what runs on both hosts and remove them (whatever is left)
#
# Needs root, iproute2 and util-linux. This VM's kernel has no netem: extra delay or loss
# belongs in the scenario's network emulator.
set -euo pipefail

[ $# -ge 2 ] || { echo "usage: netns.sh up|exec|cut|down TAG [A|B CMD...]" >&2; exit 2; }
cmd="$1" tag="$2"
shift 2
case "$tag" in *[!0-9a-z]* | "") echo "netns.sh: TAG is digits and small letters, not '$tag'" >&2; exit 2 ;; esac
ns_a="tscA$tag" ns_b="tscB$tag" veth_a="tvA$tag" veth_b="tvB$tag"
# The mount namespaces are kept by binding them to files here (a private mount of its own, as
# `unshare --mount=FILE` needs).
mounts="/run/tsc-netns/$tag"

netns_of() {
  case "$1" in
    A) echo "$ns_a" ;;
    B) echo "$ns_b" ;;
    *) echo "netns.sh: the host is A or B, not '$1'" >&2; exit 2 ;;
  esac
}

case "$cmd" in
  up)
    if ! err=$(ip netns add "$ns_a" 2>&1); then
      echo "cannot create network namespaces here ($err); run as root" >&2
      exit 77
    fi
    ip netns add "$ns_b"
    ip link add "$veth_a" type veth peer name "$veth_b"
    ip link set "$veth_a" netns "$ns_a"
    ip link set "$veth_b" netns "$ns_b"
    ip -n "$ns_a" addr add 10.77.0.1/24 dev "$veth_a"
    ip -n "$ns_b" addr add 10.77.0.2/24 dev "$veth_b"
    for ns in "$ns_a" "$ns_b"; do ip -n "$ns" link set lo up; done
    ip -n "$ns_a" link set "$veth_a" up
    ip -n "$ns_b" link set "$veth_b" up
    mkdir -p "$mounts"
    mount --bind "$mounts" "$mounts"
    mount --make-private "$mounts"
    for side in A B; do
      touch "$mounts/$side"
      unshare --mount="$mounts/$side" --propagation private mount -t tmpfs -o mode=1777 tmpfs /dev/shm
    done
    ;;
  exec)
    [ $# -ge 2 ] || { echo "usage: netns.sh exec TAG A|B CMD..." >&2; exit 2; }
    side="$1" ns=$(netns_of "$1")
    shift
    # In the caller's working folder (the same path in the host's mount namespace), so relative
    # paths given to the command mean what they meant to the caller.
    exec nsenter --net="/run/netns/$ns" --mount="$mounts/$side" --wdns="$PWD" -- "$@"
    ;;
  cut)
    ip -n "$ns_b" link set "$veth_b" down
    ;;
  down)
    for ns in "$ns_a" "$ns_b"; do
      for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -9 "$pid" 2>/dev/null || true; done
    done
    for side in A B; do umount "$mounts/$side" 2>/dev/null || true; done
    umount "$mounts" 2>/dev/null || true
    rm -rf "$mounts"
    for ns in "$ns_a" "$ns_b"; do ip netns del "$ns" 2>/dev/null || true; done
    ;;
  *)
    echo "netns.sh: up, exec, cut or down, not '$cmd'" >&2
    exit 2
    ;;
esac
