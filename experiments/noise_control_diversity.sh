#!/usr/bin/env bash
# Noise control's effect (docs/algorithm.md §6; docs/results.md): synthesizes from one checkpoint with and
# without noise control, same seed and budget, detector off so every trajectory has the full
# horizon, and prints the mean pairwise distance between the trajectories of one initial state
# (`rtdiff analyze`'s diversity) with the fidelity numbers beside it.
#
#   bash experiments/noise_control_diversity.sh [build_dir] MODEL_DIR DATA.hdf5 [transitions] [steps] [seed]
set -euo pipefail
BUILD_DIR="${1:-build}"
MODEL="${2:?model directory}"
DATA="${3:?dataset file}"
NUM_TRANSITIONS="${4:-16000}"
STEPS="${5:-64}"
SEED="${6:-1}"
RTDIFF="$BUILD_DIR/bin/rtdiff"
OUT="$(mktemp -d)"
trap 'rm -rf "$OUT"' EXIT

printf "%-14s %10s %8s %8s %10s %8s\n" noise_control diversity pairs ks_mean model_err in2out
for nc in on off; do
  flag=""
  [ "$nc" = off ] && flag="--no-noise-control"
  "$RTDIFF" synthesize --model "$MODEL" --num-transitions "$NUM_TRANSITIONS" --seed "$SEED" \
    --steps "$STEPS" --threads 1 --no-ood $flag --out "$OUT/$nc.hdf5" > /dev/null
  "$RTDIFF" analyze --model "$MODEL" --data "$DATA" --synthetic "$OUT/$nc.hdf5" --json | tail -n 1 |
    /usr/bin/python3 -c '
import json, sys
j = json.load(sys.stdin)
t = j["transition_types"] or {"in2out": float("nan")}
print("%-14s %10.4f %8d %8.4f %10.4f %8.4f" % (sys.argv[1], j["diversity"], j["diversity_pairs"],
      j["ks_mean"], j["model_error_mean"], t["in2out"]))' "$nc"
done
