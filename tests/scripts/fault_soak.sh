#!/usr/bin/env bash
# Fault soak: rounds of one synthesis request through a local coordinator and three
# workers, each round with one random fault injected mid-stream, and how many rounds ended with a
# file bit-identical to local synthesis. Target: every round.
#
#   bash tests/scripts/fault_soak.sh [BUILD_DIR=build] [ROUNDS=100] [OUT_DIR=out/fault_soak]
#
# Faults (one per round, drawn with RTDIFF_SOAK_SEED, default 1):
#   none                 no fault (the control)
#   worker-kill9         SIGKILL a random worker, start a new one
#   worker-stop          SIGSTOP a random worker for 3 s (it is dropped after 1.5 s), then SIGCONT
#   worker-term          SIGTERM a random worker (it drains), start a new one once it exited
#   coordinator-kill9    SIGKILL the coordinator, start a new one on the same port (the client
#                        resumes the stream)
#   coordinator-term     SIGTERM the coordinator (it drains for up to 2 s), start a new one
# The request: 24476 transitions (6 jobs of ~1 s on one core) of an untrained W1024 depth-6
# reverse model, 24 Heun steps, 16 states per job, no OOD cut; the reference is `rtdiff
# synthesize` run locally with the same flags and one thread, as every worker has. Each fault
# lands 0.3–2.0 s into the round. Exit 0 when every round is bit-identical, 1 otherwise; the last
# line is "fault soak: K/N rounds bit-identical". Logs: OUT_DIR/run/*.err.
set -euo pipefail
cd "$(dirname "$0")/../.."

BUILD="${1:-build}"
ROUNDS="${2:-100}"
OUT="${3:-out/fault_soak}"
BIN="$BUILD/bin"
PY=/usr/bin/python3
for b in rtdiff rtdiff-coordinator rtdiff-worker; do
  [ -x "$BIN/$b" ] || { echo "fault_soak: $BIN/$b is missing (build first)" >&2; exit 2; }
done
RANDOM=${RTDIFF_SOAK_SEED:-1}
mkdir -p "$OUT"
RUN="$OUT/run"
rm -rf "$RUN"
mkdir -p "$RUN"
FLAGS=(--model slow --num-transitions 24476 --seed 11 --steps 24 --states-per-job 16 --no-ood)

# The model and the reference file.
if [ ! -f "$OUT/repo/slow/1/manifest.json" ]; then
  "$BIN/rtdiff" dataset generate --env maze2d-umaze --steps 20000 --seed 0 --action-noise 0.5 \
    --out "$OUT/data.hdf5" > /dev/null
  "$BIN/rtdiff" train --data "$OUT/data.hdf5" --out "$OUT/repo/slow/1" --width 1024 --depth 6 \
    --steps 2 --threads 1 --ood-clusters 8 --overwrite > /dev/null
fi
"$BIN/rtdiff" synthesize --model "$OUT/repo/slow/1" "${FLAGS[@]:2}" --threads 1 \
  --out "$OUT/reference.hdf5" > /dev/null

coordinator_pid=""
port=0
workers=()
started=0
start_coordinator() {
  local log="$RUN/coordinator-$((++started))"
  "$BIN/rtdiff-coordinator" --listen "127.0.0.1:$port" --model-repo "$OUT/repo" \
    --heartbeat-ms 500 --drain-seconds 2 > "$log.out" 2> "$log.err" &
  coordinator_pid=$!
  for _ in $(seq 300); do
    if grep -q "listening on" "$log.out" 2> /dev/null; then
      port=$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$log.out")
      return 0
    fi
    kill -0 "$coordinator_pid" 2> /dev/null || break
    sleep 0.1
  done
  echo "fault_soak: the coordinator did not start; see $log.err" >&2
  exit 1
}
start_worker() {  # $1: slot in workers[]
  local log="$RUN/worker-$((++started))"
  "$BIN/rtdiff-worker" --coordinator "127.0.0.1:$port" --threads 1 --slots 1 \
    --cache-dir "$RUN/cache-$1" --drain-seconds 2 > "$log.out" 2> "$log.err" &
  workers[$1]=$!
}
wait_gone() {  # $1: pid; at most 20 s, then SIGKILL
  for _ in $(seq 200); do
    kill -0 "$1" 2> /dev/null || { wait "$1" 2> /dev/null || true; return 0; }
    sleep 0.1
  done
  kill -KILL "$1" 2> /dev/null || true
  wait "$1" 2> /dev/null || true
}
cleanup() {
  local pid
  for pid in "${workers[@]}" "$coordinator_pid"; do
    [ -n "$pid" ] && kill -KILL "$pid" 2> /dev/null || true
  done
  wait 2> /dev/null || true
}
trap cleanup EXIT

start_coordinator
for w in 0 1 2; do start_worker "$w"; done

faults=(none worker-kill9 worker-stop worker-term coordinator-kill9 coordinator-term)
identical=0
for round in $(seq "$ROUNDS"); do
  fault=${faults[$((RANDOM % ${#faults[@]}))]}
  out="$RUN/round.hdf5"
  rm -f "$out"
  "$BIN/rtdiff" synthesize --server "127.0.0.1:$port" "${FLAGS[@]}" --deadline 300 \
    --out "$out" > "$RUN/client.out" 2> "$RUN/client.err" &
  client=$!
  sleep "$(printf '0.%d' $((3 + RANDOM % 8)))"
  [ $((RANDOM % 2)) -eq 0 ] && sleep 1
  w=$((RANDOM % 3))
  case "$fault" in
    worker-kill9) kill -KILL "${workers[$w]}"; wait_gone "${workers[$w]}"; start_worker "$w" ;;
    worker-stop) kill -STOP "${workers[$w]}"; sleep 3; kill -CONT "${workers[$w]}" ;;
    worker-term) kill -TERM "${workers[$w]}"; wait_gone "${workers[$w]}"; start_worker "$w" ;;
    coordinator-kill9)
      kill -KILL "$coordinator_pid"; wait_gone "$coordinator_pid"; start_coordinator ;;
    coordinator-term)
      kill -TERM "$coordinator_pid"; wait_gone "$coordinator_pid"; start_coordinator ;;
  esac
  rc=0
  wait "$client" || rc=$?
  verdict="failed (exit $rc: $(tail -1 "$RUN/client.err" 2> /dev/null))"
  if [ "$rc" -eq 0 ]; then
    if "$PY" - "$OUT/reference.hdf5" "$out" << 'EOF'; then
import sys
import h5py
import numpy as np

def arrays(path):
    found = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: found.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    return found

a, b = arrays(sys.argv[1]), arrays(sys.argv[2])
same = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
sys.exit(0 if same else 1)
EOF
      verdict="bit-identical"
      identical=$((identical + 1))
    else
      verdict="DIFFERENT"
    fi
  fi
  echo "round $round: $fault: $verdict"
done
echo "fault soak: $identical/$ROUNDS rounds bit-identical"
[ "$identical" -eq "$ROUNDS" ]
