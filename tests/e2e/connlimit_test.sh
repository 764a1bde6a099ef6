#!/usr/bin/env bash
# deploy/connlimit.sh against a real coordinator in a network namespace: with a limit of 4, a
# fifth connection from one address is reset while the four stay up, a freed one is usable again,
# re-adding is a no-op, and --remove lifts the limit. Needs root (ip netns, iptables); exits 77
# (ctest: skipped) without it.
#
#   bash tests/e2e/connlimit_test.sh COORDINATOR_BINARY
set -euo pipefail
coordinator="$1"
here="$(cd "$(dirname "$0")/../.." && pwd)"
if [[ "$(id -u)" != 0 ]] || ! command -v iptables > /dev/null || ! command -v ip > /dev/null; then
  echo "connlimit_test: needs root, ip and iptables; skipped"
  exit 77
fi
ns="rtdiff-cl-$$"
host_if="rtcl$(($$ % 100000))h"
peer="rtcl$(($$ % 100000))n"
subnet="10.214.$(($$ % 200 + 20))"
work="$(mktemp -d)"
pid=""
cleanup() {
  [[ -n "$pid" ]] && kill -INT "$pid" 2> /dev/null && wait "$pid" 2> /dev/null || true
  ip netns del "$ns" 2> /dev/null || true
  ip link del "$host_if" 2> /dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
ip netns add "$ns"
ip link add "$host_if" type veth peer name "$peer"
ip link set "$peer" netns "$ns"
ip addr add "$subnet.1/30" dev "$host_if" && ip link set "$host_if" up
ip netns exec "$ns" ip addr add "$subnet.2/30" dev "$peer"
ip netns exec "$ns" ip link set "$peer" up
ip netns exec "$ns" ip link set lo up

mkdir -p "$work/repo"
ip netns exec "$ns" "$coordinator" --listen "$subnet.2:0" --model-repo "$work/repo" --insecure \
  > "$work/coordinator.log" 2>&1 &
pid=$!
port=""
for _ in $(seq 1 100); do
  port="$(grep -o 'rtdiff-coordinator listening on .*:[0-9]*$' "$work/coordinator.log" |
    grep -o '[0-9]*$' || true)"
  [[ -n "$port" ]] && break
  sleep 0.1
done
[[ -n "$port" ]] || { echo "FAIL: the coordinator did not start"; cat "$work/coordinator.log"; exit 1; }

limit() { ip netns exec "$ns" bash "$here/deploy/connlimit.sh" "$@"; }
out="$(limit "$port" 4)"
[[ "$out" == *"limited to 4 connections per address"* ]] || { echo "FAIL: $out"; exit 1; }
out="$(limit "$port" 4)"
[[ "$out" == *"already limited"* ]] || { echo "FAIL: re-adding: $out"; exit 1; }
[[ "$(ip netns exec "$ns" iptables -S INPUT | grep -c 'rtdiff connlimit')" == 1 ]] ||
  { echo "FAIL: re-adding duplicated the rule"; exit 1; }
if limit "$port" zero 2> "$work/err"; then echo "FAIL: MAX 'zero' accepted"; exit 1; fi
grep -q "MAX 'zero' is not a positive number" "$work/err" || { cat "$work/err"; exit 1; }

# Four connections stay up, the fifth is reset at its SYN, a freed slot takes a new connection.
/usr/bin/python3 - "$subnet.2" "$port" 4 <<'PY'
import socket, sys, time
host, port, limit = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def connect():
    s = socket.create_connection((host, port), timeout=5)
    return s
held = [connect() for _ in range(limit)]
try:
    connect()
    sys.exit("FAIL: connection %d was accepted past the limit" % (limit + 1))
except ConnectionRefusedError:
    pass
for s in held:  # the four are still open: the server has not closed them
    s.setblocking(False)
    try:
        if s.recv(1) == b"":
            sys.exit("FAIL: a held connection was closed")
    except BlockingIOError:
        pass
held.pop().close()
time.sleep(0.2)
held.append(connect())
print("connlimit_test: 4 held, the 5th reset, a freed slot reused")
PY

out="$(limit "$port" --remove)"
[[ "$out" == *"removed the limit of 4"* ]] || { echo "FAIL: $out"; exit 1; }
/usr/bin/python3 - "$subnet.2" "$port" <<'PY'
import socket, sys
held = [socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=5) for _ in range(8)]
print("connlimit_test: 8 connections after --remove")
PY
echo "connlimit_test: ok"
