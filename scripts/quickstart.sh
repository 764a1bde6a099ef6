#!/usr/bin/env bash
# The quickstart on built-in defaults, end to end through the service: set up and build
# (scripts/setup.sh), generate a small maze2d-umaze dataset, train a small reverse-direction
# model, start an rtdiff-coordinator and two rtdiff-workers on loopback, synthesize through them,
# read the same stream from Python (the rtdiff package), analyse what came back, print a summary,
# and shut everything down. A few minutes on a 2-core
# machine. Outputs go to ${RTDIFF_QUICKSTART_DIR:-out/quickstart}.
#
# The service runs as it would on a network (docs/security.md): TLS with certificates from
# deploy/make_certs.sh, workers known by their SPIFFE certificates, the client with a bearer token.
#
# Knobs (environment): RTDIFF_QUICKSTART_TRAIN_STEPS (default 16000), RTDIFF_QUICKSTART_TRANSITIONS
# (default 20000), RTDIFF_QUICKSTART_PORT (default 0: any free port), RTDIFF_QUICKSTART_INSECURE=1
# (plaintext on loopback, no certificates or tokens; said so in the output).
set -euo pipefail
cd "$(dirname "$0")/.."
# Only the three binaries it runs and the Python package (not the test suite).
RTDIFF_BUILD_TARGETS="rtdiff rtdiff-coordinator rtdiff-worker rtdiff_python" bash scripts/setup.sh
BUILD_DIR="${RTDIFF_BUILD_DIR:-build}"
BIN="$BUILD_DIR/bin"
OUT="${RTDIFF_QUICKSTART_DIR:-out/quickstart}"
TRAIN_STEPS="${RTDIFF_QUICKSTART_TRAIN_STEPS:-16000}"
TRANSITIONS="${RTDIFF_QUICKSTART_TRANSITIONS:-20000}"
PORT="${RTDIFF_QUICKSTART_PORT:-0}"
INSECURE="${RTDIFF_QUICKSTART_INSECURE:-0}"
mkdir -p "$OUT"
DATA="$OUT/maze2d-umaze.hdf5"
MODEL="$OUT/repo/umaze/1"

pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2> /dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2> /dev/null || true; done
  pids=()
}
trap stop_all EXIT

# Waits up to 60 s for a line starting with $2 in log file $1; prints it.
wait_for_line() {
  for _ in $(seq 600); do
    if line=$(grep -m1 "^$2" "$1" 2> /dev/null); then
      echo "$line"
      return 0
    fi
    sleep 0.1
  done
  echo "quickstart: no '$2' line in $1; its stderr:" >&2
  cat "${1%.out}.err" >&2 || true
  return 1
}

echo "== 1. Generate a maze2d-umaze dataset with D4RL's procedure (100k steps, noisy actions)"
"$BIN/rtdiff" dataset generate --env maze2d-umaze --steps 100000 --seed 0 --action-noise 0.5 \
  --out "$DATA"

echo "== 2. Train a small reverse model (horizon 32, state increments, width 256, depth 3, $TRAIN_STEPS steps)"
"$BIN/rtdiff" train --data "$DATA" --out "$MODEL" --overwrite --direction reverse --horizon 32 \
  --width 256 --depth 3 --steps "$TRAIN_STEPS" --seed 0 | tail -n 3

CERTS="$OUT/certs"
coordinator_security=()
client_security=()
worker_flags() { :; }
if [ "$INSECURE" = 1 ]; then
  echo "== 3. Start a coordinator and two workers on 127.0.0.1 (RTDIFF_QUICKSTART_INSECURE=1: plaintext, no certificates, no tokens)"
else
  echo "== 3. Start a coordinator and two workers on 127.0.0.1 (TLS, worker certificates, a client token)"
  bash deploy/make_certs.sh "$CERTS" --worker quickstart-1 --worker quickstart-2 --client trainer \
    --token trainer umaze 4
  coordinator_security=(--tls-cert "$CERTS/coordinator.pem" --tls-key "$CERTS/coordinator.key"
    --tls-ca "$CERTS/ca.pem" --auth-tokens "$CERTS/auth-tokens")
  client_security=(--tls-cert "$CERTS/client-trainer.pem" --tls-key "$CERTS/client-trainer.key"
    --tls-ca "$CERTS/ca.pem" --auth-token-file "$CERTS/trainer.token")
  worker_flags() {
    echo --tls-cert "$CERTS/worker-$1.pem" --tls-key "$CERTS/worker-$1.key" --tls-ca "$CERTS/ca.pem"
  }
fi
"$BIN/rtdiff-coordinator" --listen "127.0.0.1:$PORT" --model-repo "$OUT/repo" \
  --metrics-listen 127.0.0.1:0 "${coordinator_security[@]}" \
  > "$OUT/coordinator.out" 2> "$OUT/coordinator.err" &
pids+=($!)
address=$(wait_for_line "$OUT/coordinator.out" "rtdiff-coordinator listening on" | awk '{print $NF}')
metrics=$(wait_for_line "$OUT/coordinator.out" "metrics on" | awk '{print $NF}')
echo "coordinator at $address (metrics at http://$metrics/metrics)"
for i in 1 2; do
  # shellcheck disable=SC2046 # worker_flags prints paths without spaces
  "$BIN/rtdiff-worker" --coordinator "$address" --threads 1 --slots 1 \
    --cache-dir "$OUT/worker-cache-$i" --worker-id "quickstart-$i" $(worker_flags "quickstart-$i") \
    > "$OUT/worker-$i.out" 2> "$OUT/worker-$i.err" &
  pids+=($!)
  wait_for_line "$OUT/worker-$i.out" "rtdiff-worker"
done

echo "== 4. Synthesize $TRANSITIONS transitions through the service"
"$BIN/rtdiff" synthesize --server "$address" "${client_security[@]}" --model umaze \
  --num-transitions "$TRANSITIONS" --seed 1 --steps 32 --threads 1 --out "$OUT/aug.hdf5" |
  tee "$OUT/synthesize.log" | tail -n 1

echo "== 4b. The same stream from Python (docs/python.md)"
python_client="client = rtdiff.Client('$address')"
if [ "$INSECURE" != 1 ]; then
  python_client="client = rtdiff.Client('$address', token=open('$CERTS/trainer.token').read().strip(), tls_ca='$CERTS/ca.pem', tls_cert='$CERTS/client-trainer.pem', tls_key='$CERTS/client-trainer.key')"
fi
python_read="data = client.synthesize('umaze', $TRANSITIONS, seed=1, sampling_steps=32).to_numpy()"
echo "PYTHONPATH=$BUILD_DIR/python /usr/bin/python3 -c \"import rtdiff; $python_client; $python_read\""
PYTHONPATH="$BUILD_DIR/python" /usr/bin/python3 - "$OUT/aug.hdf5" <<PY
import sys
import h5py
import numpy as np
import rtdiff
$python_client
$python_read
with h5py.File(sys.argv[1], "r") as f:
    same = all(np.array_equal(data[k], f[k][()].astype(data[k].dtype)) for k in rtdiff.BATCH_KEYS)
print("python: %d transitions into numpy, %s the CLI's file" % (len(data["rewards"]),
      "bit-identical to" if same else "DIFFERENT from"))
sys.exit(0 if same else 1)
PY

echo "== 5. Analyse the synthetic transitions against the dataset"
"$BIN/rtdiff" analyze --model "$MODEL" --data "$DATA" --synthetic "$OUT/aug.hdf5" \
  --plot "$OUT/trajectories.png" --json > "$OUT/analysis.log"
scrape=$(/usr/bin/python3 -c "import urllib.request, sys; print(urllib.request.urlopen('http://$metrics/metrics', timeout=5).read().decode())")

echo "== 6. Stop the service"
stop_all

echo "== Summary"
/usr/bin/python3 - "$OUT/analysis.log" "$OUT/synthesize.log" "$scrape" <<'PY'
import json, re, sys
analysis = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
synth = open(sys.argv[2]).read()
rate = re.search(r"\(([0-9.]+) transitions/s\)", synth)
jobs = re.search(r'^rtdiff_jobs_total\{status="completed"\} ([0-9.e+]+)', sys.argv[3], re.M)
t = analysis["transition_types"]
print(f"transitions      {analysis['synthetic_transitions']} in {analysis['trajectories']} trajectories "
      f"({int(float(jobs.group(1))) if jobs else '?'} jobs on 2 workers, the Python re-read's included)")
print(f"mean kept length {analysis['mean_length']:.2f} of 32 (the OOD detector cuts where a trajectory leaves the data)")
print(f"In2Out           {t['in2out']:.4f}   (In2In {t['in2in']:.3f}, Out2In {t['out2in']:.3f}, Out2Out {t['out2out']:.3f})")
print(f"model error      {analysis['model_error_mean']:.4f} mean, {analysis['model_error_median']:.4f} median "
      "(MuJoCo one-step ||T(s,a) - s'||^2; a real step's is ~1e-13)")
print(f"step length      {analysis['step_length_ratio']:.2f}x the dataset's ({analysis['mean_step_length']:.4f} vs "
      f"{analysis['real_mean_step_length']:.4f} per step)")
print(f"throughput       {rate.group(1) if rate else '?'} transitions/s through coordinator + 2 workers")
print(f"files            {sys.argv[1].rsplit('/', 1)[0]}/aug.hdf5, trajectories.png")
PY
echo "python           the same stream read by rtdiff.Client into numpy, bit-identical (the one-liner in step 4b; docs/python.md)"
if [ "$INSECURE" = 1 ]; then
  echo "security         none: plaintext on loopback (RTDIFF_QUICKSTART_INSECURE=1)"
else
  echo "security         TLS; workers by SPIFFE certificate; client token (certificates in $CERTS)"
fi
