#!/usr/bin/env bash
# Runs an rtdiff service on this machine: one rtdiff-coordinator and K rtdiff-workers as local
# processes on 127.0.0.1, until Ctrl-C or SIGTERM, which stop all of them cleanly.
#
#   bash deploy/local_cluster.sh [--tls] BUILD_DIR MODEL_REPO [K=2] [PORT=0]
#
#   --tls       run it as on a network (docs/security.md): certificates from deploy/make_certs.sh
#               in RUN_DIR/certs, TLS on the coordinator, each worker with its own SPIFFE
#               certificate, and a client token (RUN_DIR/certs/trainer.token, any model, 16
#               calls); the "try" line shows the client flags. Without it: plaintext on loopback.
#   BUILD_DIR   a build tree with bin/rtdiff-coordinator and bin/rtdiff-worker (e.g. build)
#   MODEL_REPO  the model repository, checkpoints in MODEL_REPO/<name>/<version>/
#   K           number of workers (default 2)
#   PORT        coordinator gRPC port on 127.0.0.1 (default 0: any free port; the one taken is
#               printed)
#
# Environment knobs:
#   RTDIFF_RUN_DIR         where logs and worker caches go (default: a new /tmp/rtdiff-cluster.*)
#   RTDIFF_WORKER_THREADS  --threads per worker job (default 1; results depend on it)
#   RTDIFF_WORKER_SLOTS    --slots per worker (default 1)
#   RTDIFF_WAIT_SECONDS    how long to wait for each process to come up (default 60)
#
# Once everything is up it prints "rtdiff cluster ready: coordinator at 127.0.0.1:PORT ..." and
# writes the address to RUN_DIR/address. Each process logs to RUN_DIR/<name>.out (stdout: the
# "listening" / "registered" lines) and RUN_DIR/<name>.err (its log). If a process does not come
# up in time, or one exits while the cluster runs, the script prints that process's stderr log,
# stops the others and exits 1.
set -euo pipefail

usage() {
  echo "usage: bash $0 [--tls] BUILD_DIR MODEL_REPO [K=2] [PORT=0]" >&2
  exit 2
}
TLS=0
if [ "${1:-}" = "--tls" ]; then
  TLS=1
  shift
fi
if [ $# -lt 2 ] || [ $# -gt 4 ]; then usage; fi
BUILD_DIR=$1
MODEL_REPO=$2
K=${3:-2}
PORT=${4:-0}
THREADS=${RTDIFF_WORKER_THREADS:-1}
SLOTS=${RTDIFF_WORKER_SLOTS:-1}
WAIT_SECONDS=${RTDIFF_WAIT_SECONDS:-60}

COORDINATOR_BIN=$BUILD_DIR/bin/rtdiff-coordinator
WORKER_BIN=$BUILD_DIR/bin/rtdiff-worker
for bin in "$COORDINATOR_BIN" "$WORKER_BIN"; do
  [ -x "$bin" ] || { echo "local_cluster: $bin is missing or not executable" >&2; exit 2; }
done
[ -d "$MODEL_REPO" ] || { echo "local_cluster: model repository $MODEL_REPO is not a directory" >&2; exit 2; }
if ! [[ $K =~ ^[0-9]+$ ]] || [ "$K" -lt 1 ]; then
  echo "local_cluster: K must be an integer >= 1, got '$K'" >&2
  exit 2
fi
if ! [[ $PORT =~ ^[0-9]+$ ]] || [ "$PORT" -gt 65535 ]; then
  echo "local_cluster: PORT must be 0..65535, got '$PORT'" >&2
  exit 2
fi
[[ $WAIT_SECONDS =~ ^[0-9]+$ ]] || { echo "local_cluster: RTDIFF_WAIT_SECONDS must be an integer" >&2; exit 2; }

if [ -n "${RTDIFF_RUN_DIR:-}" ]; then
  RUN_DIR=$RTDIFF_RUN_DIR
  mkdir -p "$RUN_DIR"
else
  RUN_DIR=$(mktemp -d /tmp/rtdiff-cluster.XXXXXX)
fi
RUN_DIR=$(cd "$RUN_DIR" && pwd)
rm -f "$RUN_DIR/address"

# Job control: every process below gets its own process group, so a Ctrl-C in the terminal
# reaches only this script, and the trap sends each process exactly one SIGTERM. (Without it a
# worker would see SIGINT from the terminal and then SIGTERM from the trap, and a second stop
# signal makes rtdiff-worker exit at once, with status 1, instead of stopping cleanly.)
set -m

names=()   # process names, same order as pids; index 0 is the coordinator
pids=()
status=()  # exit status once a process has been reaped (wait), else empty
cleaned_up=0

log() { echo "local_cluster: $*" >&2; }

# reap INDEX: collects the exit status of a process that has exited (once).
reap() {
  local rc=0
  [ -n "${status[$1]}" ] && return 0
  wait "${pids[$1]}" 2> /dev/null || rc=$?
  status[$1]=$rc
}

# Sends signal $1 to the given indices of pids, waits up to 15 s for them, then SIGKILLs the rest.
stop_indices() {
  local signal="$1" i deadline=$((SECONDS + 15)) alive
  shift
  for i in "$@"; do
    if [ -z "${status[$i]}" ]; then kill "-$signal" "${pids[$i]}" 2> /dev/null || true; fi
  done
  while :; do
    alive=0
    for i in "$@"; do
      if kill -0 "${pids[$i]}" 2> /dev/null; then alive=1; fi
    done
    [ "$alive" -eq 0 ] && break
    if [ "$SECONDS" -ge "$deadline" ]; then
      for i in "$@"; do
        if kill -0 "${pids[$i]}" 2> /dev/null; then
          log "${names[$i]} (pid ${pids[$i]}) did not stop within 15 s; killing it"
          kill -KILL "${pids[$i]}" 2> /dev/null || true
        fi
      done
      break
    fi
    sleep 0.1
  done
  for i in "$@"; do
    reap "$i"
    log "${names[$i]} (pid ${pids[$i]}) exited with status ${status[$i]}"
  done
}

# Stops the workers first (they leave the coordinator cleanly), then the coordinator. Runs once.
# All get SIGINT, which stops them at once: SIGTERM would drain them (let running jobs and
# requests finish, up to --drain-seconds), pointless when the whole cluster is going away.
cleanup() {
  [ "$cleaned_up" -eq 1 ] && return 0
  cleaned_up=1
  trap '' INT TERM  # a second Ctrl-C must not interrupt the shutdown half way
  [ "${#pids[@]}" -eq 0 ] && return 0
  log "stopping ${#pids[@]} processes"
  local worker_indices=() i
  for i in "${!pids[@]}"; do
    [ "$i" -gt 0 ] && worker_indices+=("$i")
  done
  [ "${#worker_indices[@]}" -gt 0 ] && stop_indices INT "${worker_indices[@]}"
  stop_indices INT 0
  rm -f "$RUN_DIR/address"
  log "stopped; logs in $RUN_DIR"
}
on_signal() {
  log "received $1"
  cleanup
  # Conventional status for death by signal (130 for INT, 143 for TERM).
  [ "$1" = INT ] && exit 130
  exit 143
}
trap cleanup EXIT
trap 'on_signal INT' INT
trap 'on_signal TERM' TERM

# start NAME COMMAND...: runs COMMAND in the background with stdout to RUN_DIR/NAME.out and
# stderr to RUN_DIR/NAME.err.
start() {
  local name=$1
  shift
  "$@" < /dev/null > "$RUN_DIR/$name.out" 2> "$RUN_DIR/$name.err" &
  names+=("$name")
  pids+=($!)
  status+=("")
}

# Prints the stderr log of process index $1 and why it is being shown ($2).
report_failure() {
  local i=$1 why=$2 err="$RUN_DIR/${names[$1]}.err"
  log "${names[$i]} (pid ${pids[$i]}) $why; its stderr ($err):"
  if [ -s "$err" ]; then
    tail -n 40 "$err" | sed 's/^/    /' >&2
  else
    echo "    (empty)" >&2
  fi
}

# wait_for_line INDEX PREFIX: waits up to WAIT_SECONDS for a stdout line of process INDEX that
# starts with PREFIX and puts it in LINE. Fails at once if the process exits first. (Not to be
# called in $(...): a subshell cannot reap this shell's children.)
LINE=""
wait_for_line() {
  local i=$1 prefix=$2 out="$RUN_DIR/${names[$1]}.out"
  local deadline=$((SECONDS + WAIT_SECONDS))
  while :; do
    if LINE=$(grep -m1 -- "^$prefix" "$out" 2> /dev/null); then
      return 0
    fi
    if ! kill -0 "${pids[$i]}" 2> /dev/null; then
      reap "$i"
      report_failure "$i" "exited with status ${status[$i]} before printing '$prefix'"
      return 1
    fi
    if [ "$SECONDS" -ge "$deadline" ]; then
      report_failure "$i" "printed no '$prefix' line within $WAIT_SECONDS s"
      return 1
    fi
    sleep 0.1
  done
}

log "run directory $RUN_DIR"
coordinator_security=()
client_security=()
worker_security() { :; }
if [ "$TLS" = 1 ]; then
  CERTS="$RUN_DIR/certs"
  worker_names=()
  for w in $(seq 1 "$K"); do worker_names+=(--worker "local-$w"); done
  bash "$(dirname "$0")/make_certs.sh" "$CERTS" "${worker_names[@]}" --client trainer \
    --token trainer '*' 16 > /dev/null
  coordinator_security=(--tls-cert "$CERTS/coordinator.pem" --tls-key "$CERTS/coordinator.key"
    --tls-ca "$CERTS/ca.pem" --auth-tokens "$CERTS/auth-tokens")
  client_security=(--tls-cert "$CERTS/client-trainer.pem" --tls-key "$CERTS/client-trainer.key"
    --tls-ca "$CERTS/ca.pem" --auth-token-file "$CERTS/trainer.token")
  worker_security() {
    echo --tls-cert "$CERTS/worker-$1.pem" --tls-key "$CERTS/worker-$1.key" --tls-ca "$CERTS/ca.pem"
  }
  log "TLS: certificates and the client token in $CERTS"
fi
start coordinator "$COORDINATOR_BIN" --listen "127.0.0.1:$PORT" --model-repo "$MODEL_REPO" \
  --metrics-listen 127.0.0.1:0 "${coordinator_security[@]}"
wait_for_line 0 "rtdiff-coordinator listening on " || exit 1
ADDRESS=${LINE##* }
wait_for_line 0 "metrics on " || exit 1
METRICS=${LINE##* }
log "coordinator (pid ${pids[0]}) listening on $ADDRESS, metrics at http://$METRICS/metrics"

for w in $(seq 1 "$K"); do
  mkdir -p "$RUN_DIR/worker-$w/cache"
  # Each worker its own cache directory: two workers sharing one would both download into it.
  # shellcheck disable=SC2046 # worker_security prints paths without spaces
  start "worker-$w" "$WORKER_BIN" --coordinator "$ADDRESS" --worker-id "local-$w" \
    --threads "$THREADS" --slots "$SLOTS" --cache-dir "$RUN_DIR/worker-$w/cache" \
    $(worker_security "local-$w")
done
for w in $(seq 1 "$K"); do
  wait_for_line "$w" "rtdiff-worker local-$w registered with " || exit 1
  log "worker-$w (pid ${pids[$w]}) registered"
done

echo "$ADDRESS" > "$RUN_DIR/address"
echo "rtdiff cluster ready: coordinator at $ADDRESS (metrics http://$METRICS/metrics)," \
  "$K workers x $SLOTS slots x $THREADS threads, logs in $RUN_DIR"
echo "  try: $BUILD_DIR/bin/rtdiff synthesize --server $ADDRESS ${client_security[*]} --model NAME" \
  "--num-transitions 1000 --out /tmp/synthetic.hdf5"
echo "  Ctrl-C or SIGTERM (kill $$) stops the cluster"

# Wait until a signal arrives (the trap exits) or a process dies on its own (then stop the rest).
# (wait returns early when a trapped signal arrives; the trap then runs and exits.)
while :; do
  rc=0
  finished=""
  wait -n -p finished "${pids[@]}" 2> /dev/null || rc=$?
  [ -n "$finished" ] || continue  # woken by a signal whose trap did not exit, or nothing to wait
  for i in "${!pids[@]}"; do
    if [ "${pids[$i]}" = "$finished" ]; then
      status[i]=$rc
      report_failure "$i" "exited with status $rc while the cluster was running"
      exit 1  # the EXIT trap stops the others
    fi
  done
done
