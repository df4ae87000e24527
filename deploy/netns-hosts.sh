#!/usr/bin/env bash
# Several hosts on one machine, for the multi-host tests and `ttvla soak --hosts`: network
# namespaces joined by veth pairs to a bridge in a namespace of its own that forwards no multicast
# (so DDS can only discover through a Discovery Server or listed peers, as across routed
# networks). Each host's link is its eth0 (`ip -n PREFIX-I link set eth0 down` cuts it). Root.
#
#   hosts.sh up PREFIX N      hosts PREFIX-1 .. PREFIX-N with 10.66.0.1 .. 10.66.0.N/24
#   hosts.sh down PREFIX N    removes them (also what an earlier failed run left)
set -euo pipefail
action=$1 prefix=$2 count=$3
lan="$prefix-lan"
case "$action" in
  up)
    ip netns add "$lan"
    # No multicast crosses the bridge: no snooping, and no flooding to any port.
    ip -n "$lan" link add br0 type bridge mcast_snooping 0
    ip -n "$lan" link set br0 up
    for i in $(seq 1 "$count"); do
      host="$prefix-$i"
      ip netns add "$host"
      ip link add "${prefix}h$i" type veth peer name "${prefix}l$i"
      ip link set "${prefix}h$i" netns "$host"
      ip link set "${prefix}l$i" netns "$lan"
      ip -n "$lan" link set "${prefix}l$i" master br0 up
      ip netns exec "$lan" bridge link set dev "${prefix}l$i" mcast_flood off
      ip -n "$host" link set lo up
      ip -n "$host" link set "${prefix}h$i" name eth0
      ip -n "$host" addr add "10.66.0.$i/24" dev eth0
      ip -n "$host" link set eth0 up
    done
    ;;
  down)
    for i in $(seq 1 "$count"); do ip netns del "$prefix-$i" 2>/dev/null || true; done
    ip netns del "$lan" 2>/dev/null || true
    ;;
  *) echo "hosts.sh: up|down PREFIX N" >&2; exit 2 ;;
esac
