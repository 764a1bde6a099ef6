#!/usr/bin/env bash
# Reverse synthesis on a locomotion medium-replay dataset (docs/results.md "Locomotion"):
# two reverse models that differ only in what they do with episodes shorter than the horizon
# (--short-episodes skip | mask), each synthesizing the same number of transitions, analyzed
# against MuJoCo: kept length, transition types (In2Out), one-step model error, step length
# against the data's. Prints one table row per model.
#
#   bash experiments/locomotion_reverse.sh BUILD DATA OUT [train_steps] [width] [depth]
#
# RTDIFF_REVERSE_TRANSITIONS (20000), RTDIFF_REVERSE_SAMPLING_STEPS (32), RTDIFF_REVERSE_HORIZON (32),
# RTDIFF_REVERSE_MODES ("skip mask": the --short-episodes modes, one model each).
set -euo pipefail
BUILD_DIR="${1:?build dir}"
DATA="${2:?dataset, e.g. hopper-medium-replay.hdf5}"
OUT="${3:?output dir}"
TRAIN_STEPS="${4:-10000}"
WIDTH="${5:-256}"
DEPTH="${6:-3}"
TRANSITIONS="${RTDIFF_REVERSE_TRANSITIONS:-20000}"
SAMPLING_STEPS="${RTDIFF_REVERSE_SAMPLING_STEPS:-32}"
HORIZON="${RTDIFF_REVERSE_HORIZON:-32}"
MODES="${RTDIFF_REVERSE_MODES:-skip mask}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
mkdir -p "$OUT"

for mode in $MODES; do
  model="$OUT/repo/$mode/1"
  if [ ! -f "$model/manifest.json" ]; then
    "$RTDIFF" train --data "$DATA" --out "$model" --direction reverse --horizon "$HORIZON" \
      --width "$WIDTH" --depth "$DEPTH" --steps "$TRAIN_STEPS" --short-episodes "$mode" \
      --seed 0 --threads 1 --overwrite | tail -n 1
  fi
  [ -f "$OUT/$mode.hdf5" ] || "$RTDIFF" synthesize --model "$model" \
    --num-transitions "$TRANSITIONS" --steps "$SAMPLING_STEPS" --seed 1 --threads 1 \
    --out "$OUT/$mode.hdf5" | tail -n 1
  "$RTDIFF" analyze --model "$model" --data "$DATA" --synthetic "$OUT/$mode.hdf5" --json |
    tail -n 1 > "$OUT/$mode.json"
done

# shellcheck disable=SC2086 # the modes are words
/usr/bin/python3 - "$OUT" $MODES <<'PY'
import json, sys
out, modes = sys.argv[1], sys.argv[2:]
print("| short episodes | mean kept length | In2In | In2Out | Out2In | Out2Out | model error median "
      "(real) | step length / real |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for mode in modes:
    j = json.load(open("%s/%s.json" % (out, mode)))
    t = j["transition_types"]
    def f(v, fmt="%.4f"):
        return "n/a" if v is None else fmt % v
    print("| %s | %s | %s | %s | %s | %s | %s (%s) | %s |" % (
        mode, f(j["mean_length"], "%.2f"), f(t["in2in"], "%.3f"), f(t["in2out"]),
        f(t["out2in"]), f(t["out2out"]), f(j["model_error_median"]),
        f(j.get("real_model_error_mean"), "%.2g"), f(j["step_length_ratio"], "%.2f")))
PY
