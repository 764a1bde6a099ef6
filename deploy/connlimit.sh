#!/usr/bin/env bash
# Per-client connection limit for the coordinator's gRPC port: at most MAX TCP connections at once
# from one source address (IPv4, netfilter `connlimit`); a connection past that is reset at its
# SYN, before gRPC (or TLS) spends anything on it. gRPC 1.51's C++ server has no per-peer hook at
# accept, so this limit lives in the host's netfilter (docs/security.md, "Connection limits").
#
#   sudo bash deploy/connlimit.sh PORT MAX      add the rule (idempotent: nothing if present)
#   sudo bash deploy/connlimit.sh PORT --remove remove it
#
# Kubernetes: run it in the coordinator pod's network namespace (an init container with
# NET_ADMIN), or enforce the same at the node or a load balancer.
set -euo pipefail
usage() { echo "usage: deploy/connlimit.sh PORT MAX|--remove" >&2; exit 2; }
[[ $# -eq 2 ]] || usage
port="$1"
[[ "$port" =~ ^[0-9]+$ && "$port" -ge 1 && "$port" -le 65535 ]] ||
  { echo "connlimit: PORT '$port' is not a TCP port (1-65535)" >&2; exit 2; }
command -v iptables > /dev/null || { echo "connlimit: iptables is not installed" >&2; exit 1; }
rule() {
  iptables "$1" INPUT -p tcp --syn --dport "$port" -m connlimit --connlimit-above "$max" \
    --connlimit-mask 32 -m comment --comment "rtdiff connlimit" -j REJECT --reject-with tcp-reset
}
if [[ "$2" == "--remove" ]]; then
  max="$(iptables -S INPUT | grep -- "--dport $port .*rtdiff connlimit" |
    grep -o -- '--connlimit-above [0-9]*' | awk '{print $2}' | head -n 1)"
  [[ -n "$max" ]] || { echo "connlimit: no rtdiff rule for port $port"; exit 0; }
  rule -D
  echo "connlimit: removed the limit of $max connections per address on port $port"
  exit 0
fi
max="$2"
[[ "$max" =~ ^[0-9]+$ && "$max" -ge 1 ]] ||
  { echo "connlimit: MAX '$max' is not a positive number of connections" >&2; exit 2; }
if rule -C 2> /dev/null; then
  echo "connlimit: port $port already limited to $max connections per address"
else
  rule -A
  echo "connlimit: port $port limited to $max connections per address"
fi
