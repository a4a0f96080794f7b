#!/usr/bin/env bash
# A degraded network for one node and one peer: run inside a network
# namespace of their own (tests/lossy.rs starts it with `unshare --net`,
# nested in tests/run's), with only a loopback interface.
#
# - Loss: nftables drops PERMILLE of every 1000 UDP datagrams at random
#   where they arrive (the input hook: a drop on output would make the
#   sender's sendto fail, which is not what a lossy link does), and counts
#   what arrived and what it dropped.
# - Shaping: tc's token bucket (tbf; this kernel has no netem) at RATE
#   kbit/s with a 64-KiB burst and 20 ms of queue, so that a burst beyond
#   the rate waits in the queue, and beyond the queue is dropped; 0: none.
#
# usage: lossy-net.sh PERMILLE RATE NODE_LOG -- NODE_CMD... -- PEER_CMD...
# Prints the peer's stdout, then `NFT <json>`, `TC <json>` and
# `NODE_EXIT <code>`.
set -euo pipefail
permille=$1 rate=$2 node_log=$3
shift 3
[[ $1 == -- ]] || { echo "lossy-net.sh: expected -- before the node's command" >&2; exit 2; }
shift
node=()
while (($#)) && [[ $1 != -- ]]; do node+=("$1"); shift; done
[[ ${1:-} == -- ]] || { echo "lossy-net.sh: expected -- before the peer's command" >&2; exit 2; }
shift
peer=("$@")

ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
if [[ $(ip -o link | grep -vc ': lo:') != 0 ]]; then
  echo "lossy-net.sh: refusing to run: the namespace has a non-loopback interface" >&2
  exit 1
fi
if ((rate > 0)); then
  tc qdisc add dev lo root tbf rate "${rate}kbit" burst 64kb latency 20ms
fi
nft -f - <<NFT
table inet lossy {
  counter udp_in {}
  counter udp_dropped {}
  chain input {
    type filter hook input priority 0; policy accept;
    meta l4proto udp counter name udp_in
    meta l4proto udp numgen random mod 1000 < $permille counter name udp_dropped drop
  }
}
NFT

# LOSSY_CAPTURE=FILE: a packet capture of the namespace's loopback, for
# reading a run that went wrong (tshark's dumpcap; not used by the suite).
if [[ -n ${LOSSY_CAPTURE:-} ]]; then
  dumpcap -q -i lo -w "$LOSSY_CAPTURE" 2>/dev/null &
  cap_pid=$!
  while [[ ! -s $LOSSY_CAPTURE ]]; do sleep 0.05; done
fi

"${node[@]}" 2>"$node_log" &
node_pid=$!
status=0
"${peer[@]}" || status=$?
# SIGTERM: a job started with & in a script ignores SIGINT.
kill -TERM "$node_pid"
code=0
wait "$node_pid" || code=$?
if [[ -n ${cap_pid:-} ]]; then kill -TERM "$cap_pid"; wait "$cap_pid" || true; fi
echo "NFT $(nft -j list counters table inet lossy)"
echo "TC $(tc -s -j qdisc show dev lo)"
echo "NODE_EXIT $code"
exit "$status"
