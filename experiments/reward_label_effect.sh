#!/usr/bin/env bash
# How the reward labels of a Maze2D dataset change a trajectory model's dynamics (docs/results.md,
# "Offline RL"): the quickstart's reverse model (W256 depth 3, 16,000 steps, horizon 32) trained
# on one 100k-row maze2d-umaze dataset with three reward columns:
#   evaluation-goal  what `rtdiff dataset generate` writes (D4RL: rewards for the G cell)
#   row-goal         rewards for each row's own controller goal (infos/goal; the old labelling)
#   zero             no reward signal at all
# then 20,000 transitions synthesized (32 Heun steps) and `rtdiff analyze`d: MuJoCo one-step model
# error, kept length, In2Out. Same states, actions, seeds and budget for every variant.
#
#   bash experiments/reward_label_effect.sh [build_dir] [out_dir]     (RTDIFF_REWARD_SEEDS="0 1")
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/reward_label_effect}"
SEEDS="${RTDIFF_REWARD_SEEDS:-0 1}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
VARIANTS="evaluation-goal row-goal zero"
mkdir -p "$OUT"

[ -f "$OUT/evaluation-goal.hdf5" ] ||
  "$RTDIFF" dataset generate --env maze2d-umaze --steps 100000 --seed 0 --action-noise 0.5 \
    --out "$OUT/evaluation-goal.hdf5" | tail -n 1
/usr/bin/python3 - "$OUT" <<'PY'
import os, shutil, sys
import h5py, numpy as np
out = sys.argv[1]
src = os.path.join(out, "evaluation-goal.hdf5")
for name in ("row-goal", "zero"):
    dst = os.path.join(out, name + ".hdf5")
    if os.path.exists(dst):
        continue
    shutil.copy(src, dst + ".tmp")
    with h5py.File(dst + ".tmp", "r+") as f:
        obs, goal = f["observations"][:, :2], f["infos/goal"][:]
        r = ((np.linalg.norm(obs - goal, axis=1) <= 0.5).astype(np.float32) if name == "row-goal"
             else np.zeros(len(obs), np.float32))
        del f["rewards"]
        f.create_dataset("rewards", data=r)
    os.rename(dst + ".tmp", dst)
PY

: > "$OUT/train.cmds"
for v in $VARIANTS; do
  for seed in $SEEDS; do
    dir="$OUT/models/$v-$seed"
    [ -f "$dir/manifest.json" ] && continue
    echo "\"$RTDIFF\" train --data \"$OUT/$v.hdf5\" --out \"$dir\" --overwrite --direction reverse --horizon 32 --width 256 --depth 3 --steps 16000 --seed $seed --threads 1 > \"$OUT/train-$v-$seed.log\" 2>&1" >> "$OUT/train.cmds"
  done
done
xargs -P 2 -d '\n' -I{} bash -c '{}' < "$OUT/train.cmds"

echo "| rewards | train seed | reward mean | model error mean (median) | kept length | In2Out |"
echo "| --- | ---: | ---: | ---: | ---: | ---: |"
for v in $VARIANTS; do
  for seed in $SEEDS; do
    syn="$OUT/synthetic-$v-$seed.hdf5"
    [ -f "$syn" ] || "$RTDIFF" synthesize --model "$OUT/models/$v-$seed" --num-transitions 20000 \
      --seed 1 --steps 32 --threads 1 --out "$syn" > /dev/null
    "$RTDIFF" analyze --model "$OUT/models/$v-$seed" --data "$OUT/$v.hdf5" --synthetic "$syn" \
      --json 2> /dev/null | tail -n 1 > "$syn.json"
    /usr/bin/python3 - "$syn.json" "$OUT/$v.hdf5" "$v" "$seed" <<'PY'
import json, sys
import h5py
a = json.load(open(sys.argv[1]))
with h5py.File(sys.argv[2], "r") as f:
    reward_mean = float(f["rewards"][:].mean())
print(f"| {sys.argv[3]} | {sys.argv[4]} | {reward_mean:.3f} | {a['model_error_mean']:.3f} "
      f"({a['model_error_median']:.3f}) | {a['mean_length']:.2f} | "
      f"{a['transition_types']['in2out']:.3f} |")
PY
  done
done
