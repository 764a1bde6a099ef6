#!/usr/bin/env bash
# Reproduces docs/results.md: RTDiff's reverse synthesis vs forward synthesis on maze2d-umaze
# (or RTDIFF_RESULTS_ENV, e.g. maze2d-large)
# (the paper's Table 7 transition types, with and without the OOD detector), plus the forward
# "Short" baseline (horizon 3). Same model size, training budget and synthesis budget for all.
#
#   bash experiments/reverse_vs_forward.sh [build_dir] [out_dir] [train_steps] [width] [depth]
#
# Prints one table row per (direction, detector) and writes every artefact under out_dir.
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/results}"
TRAIN_STEPS="${3:-6000}"
WIDTH="${4:-512}"
DEPTH="${5:-4}"
MAZE_ENV="${RTDIFF_RESULTS_ENV:-maze2d-umaze}"
DATA_STEPS="${RTDIFF_RESULTS_DATA_STEPS:-300000}"
NUM_TRANSITIONS="${RTDIFF_RESULTS_TRANSITIONS:-20000}"
SAMPLING_STEPS="${RTDIFF_RESULTS_SAMPLING_STEPS:-64}"
THREADS="${RTDIFF_RESULTS_THREADS:-0}"
RTDIFF="$BUILD_DIR/bin/rtdiff"
mkdir -p "$OUT"

DATA="$OUT/$MAZE_ENV.hdf5"
if [ ! -f "$DATA" ]; then
  "$RTDIFF" dataset generate --env "$MAZE_ENV" --steps "$DATA_STEPS" --seed 0 --action-noise 0.5 \
    --out "$DATA"
fi

train() {  # name direction horizon
  local dir="$OUT/repo/$1/1"
  if [ ! -f "$dir/manifest.json" ]; then
    "$RTDIFF" train --data "$DATA" --out "$dir" --overwrite --direction "$2" --horizon "$3" \
      --width "$WIDTH" --depth "$DEPTH" --steps "$TRAIN_STEPS" --seed 0 --threads "$THREADS"
  fi
}
train reverse reverse 32
train forward forward 32
train forward-short forward 3

printf "\n%-14s %-9s %8s %8s %8s %8s %8s %8s %8s %10s\n" model detector in2in in2out out2in \
  out2out mean_len "d>dis_m" ks_mean model_err
for model in reverse forward forward-short; do
  for ood in on off; do
    flag=""
    [ "$ood" = off ] && flag="--no-ood"
    aug="$OUT/$model-ood-$ood.hdf5"
    "$RTDIFF" synthesize --model "$OUT/repo/$model/1" --num-transitions "$NUM_TRANSITIONS" --seed 1 \
      --steps "$SAMPLING_STEPS" --threads "$THREADS" $flag --out "$aug" > "$OUT/$model-ood-$ood.log"
    json=$("$RTDIFF" analyze --model "$OUT/repo/$model/1" --data "$DATA" --synthetic "$aug" --json \
      | tail -n 1)
    echo "$json" > "$OUT/$model-ood-$ood.json"
    /usr/bin/python3 - "$model" "$ood" "$json" <<'PY'
import json, sys
m, ood, j = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
t = j["transition_types"]
print("%-14s %-9s %8.4f %8.4f %8.4f %8.4f %8.2f %8.4f %8.4f %10.5f" % (
    m, ood, t["in2in"], t["in2out"], t["out2in"], t["out2out"], j["mean_length"],
    (j["states_beyond_dis_m"] if j["states_beyond_dis_m"] is not None else float("nan")), j["ks_mean"], j["model_error_mean"]))
PY
  done
done
