#!/usr/bin/env bash
# Reproduces docs/illustrative.md: on the 2-D danger-strip task (common/env/danger_strip_env.h), trains
# a forward and a reverse model of the same size and budget on the gapped detour dataset,
# synthesizes the same number of transitions from each with the OOD detector off and on, prints
# their transition types (In2Out, …) and danger-strip / gap entries, and draws the trajectories
# side by side into docs/images/danger_strip.png.
#
#   bash experiments/illustrative_danger_strip.sh [build_dir] [out_dir] [train_steps]
#
# Environment overrides (defaults in brackets): RTDIFF_ILLUS_EPISODES [200], RTDIFF_ILLUS_HORIZON
# [12], RTDIFF_ILLUS_WIDTH [256], RTDIFF_ILLUS_DEPTH [3], RTDIFF_ILLUS_TRANSITIONS [5000],
# RTDIFF_ILLUS_SAMPLING_STEPS [32], RTDIFF_ILLUS_OOD_FEATURES [raw], RTDIFF_ILLUS_TRAIN_SEED [0],
# RTDIFF_ILLUS_FIGURE [docs/images/danger_strip.png]. Dataset seed 0, synthesis seed 1. The two
# models train in parallel, one thread each (about 4 minutes in all on 2 cores).
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/danger_strip}"
TRAIN_STEPS="${3:-8000}"
EPISODES="${RTDIFF_ILLUS_EPISODES:-200}"
HORIZON="${RTDIFF_ILLUS_HORIZON:-12}"
WIDTH="${RTDIFF_ILLUS_WIDTH:-256}"
DEPTH="${RTDIFF_ILLUS_DEPTH:-3}"
NUM_TRANSITIONS="${RTDIFF_ILLUS_TRANSITIONS:-5000}"
SAMPLING_STEPS="${RTDIFF_ILLUS_SAMPLING_STEPS:-32}"
OOD_FEATURES="${RTDIFF_ILLUS_OOD_FEATURES:-raw}"
TRAIN_SEED="${RTDIFF_ILLUS_TRAIN_SEED:-0}"
FIGURE="${RTDIFF_ILLUS_FIGURE:-docs/images/danger_strip.png}"
RTDIFF="$BUILD_DIR/bin/rtdiff"
HERE="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$OUT" "$(dirname "$FIGURE")"

DATA="$OUT/danger_strip.hdf5"
"$RTDIFF" illustrate dataset --out "$DATA" --episodes "$EPISODES" --seed 0

train() {  # direction
  "$RTDIFF" train --data "$DATA" --out "$OUT/$1" --overwrite --direction "$1" \
    --horizon "$HORIZON" --width "$WIDTH" --depth "$DEPTH" --steps "$TRAIN_STEPS" --seed "$TRAIN_SEED" \
    --threads 1 --ood-features "$OOD_FEATURES" > "$OUT/train-$1.log" 2>&1
}
start=$SECONDS
train forward & forward_pid=$!
train reverse & reverse_pid=$!
wait "$forward_pid" || { cat "$OUT/train-forward.log"; exit 1; }
wait "$reverse_pid" || { cat "$OUT/train-reverse.log"; exit 1; }
tail -n 1 "$OUT/train-forward.log" "$OUT/train-reverse.log"
echo "trained both models in $((SECONDS - start)) s"

panels=()
for ood in off on; do
  for direction in forward reverse; do
    name="$direction-ood-$ood"
    flag=""
    [ "$ood" = off ] && flag="--no-ood"
    "$RTDIFF" synthesize --model "$OUT/$direction" --num-transitions "$NUM_TRANSITIONS" --seed 1 \
      --steps "$SAMPLING_STEPS" --threads 1 $flag --out "$OUT/$name.hdf5" | tail -n 1
    "$RTDIFF" illustrate in2out --model "$OUT/$direction" --synthetic "$OUT/$name.hdf5" \
      --csv "$OUT/$name.csv" --json > "$OUT/$name.txt"
    tail -n 1 "$OUT/$name.txt" > "$OUT/$name.json"
    panels+=(--panel "$direction, detector $ood" "$OUT/$name.hdf5" "$OUT/$name.csv" \
      "$OUT/$name.json")
  done
done

# Baseline: the dataset's own transitions under the (forward) checkpoint's detector.
"$RTDIFF" illustrate in2out --model "$OUT/forward" --synthetic "$DATA" --json | tail -n 1 \
  > "$OUT/dataset.json"

printf "\n%-9s %-8s %6s %8s %8s %8s %8s %8s %8s %9s\n" direction detector trajs in2in in2out \
  out2in out2out in2out% strip_in gap_in
for run in dataset:- forward:off reverse:off forward:on reverse:on; do
  direction="${run%%:*}"
  ood="${run##*:}"
  json="$OUT/$direction-ood-$ood.json"
  [ "$direction" = dataset ] && json="$OUT/dataset.json"
  /usr/bin/python3 - "$direction" "$ood" "$json" <<'PY'
import json, sys
d, ood, j = sys.argv[1], sys.argv[2], json.load(open(sys.argv[3]))
print("%-9s %-8s %6d %8d %8d %8d %8d %8.2f %8d %9d" % (
    d, ood, j["trajectories"], j["in2in"], j["in2out"], j["out2in"], j["out2out"],
    100 * j["in2out_fraction"], j["danger_entries"], j["gap_entries"]))
PY
done

/usr/bin/python3 "$HERE/plot_danger_strip.py" --data "$DATA" --out "$FIGURE" "${panels[@]}" \
  --title "danger-strip: $NUM_TRANSITIONS synthesized transitions per panel; horizon $HORIZON, width $WIDTH, depth $DEPTH, $TRAIN_STEPS steps; $OOD_FEATURES detector, in = d ≤ 1"
