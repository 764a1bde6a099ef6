#!/usr/bin/env bash
# Which window representation lets the denoiser learn the dynamics (docs/results.md
# "Window representation"): the quickstart's model size (W256 depth 3, horizon 32, 16,000 steps)
# trained on one 100k-row maze2d-umaze dataset with each variant, then 20,000 transitions
# synthesized (--steps Heun steps, detector on for trajectories, off for the transition model) and
# `rtdiff analyze`d: median one-step MuJoCo model error, mean step length against the data's, the
# share of transitions inside walls, kept length, In2Out, and how often the model's reward agrees with the env's reward of the same s
# (rounded at 0.5). Same data, seeds and budget for every variant; one row per variant.
#
#   bash experiments/window_encoding.sh [build_dir] [out_dir]
#
# Variants: RTDIFF_ENCODING_VARIANTS, entries direction:encoding:reward_weight[:train_seed]
# (default below; the seed defaults to 0).
# RTDIFF_ENCODING_TRAIN_STEPS (16000), RTDIFF_ENCODING_SAMPLING_STEPS (32),
# RTDIFF_ENCODING_PARALLEL (2).
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/window_encoding}"
VARIANTS="${RTDIFF_ENCODING_VARIANTS:-reverse:absolute:1 reverse:increments:1 reverse:absolute:0.1 reverse:increments:0.3 reverse:increments:0.1 reverse:increments:1:1 reverse:increments:0.3:1 forward:absolute:1 forward:increments:1 forward:increments:0.1 transition:absolute:1 transition:increments:1 transition:increments:0.1}"
TRAIN_STEPS="${RTDIFF_ENCODING_TRAIN_STEPS:-16000}"
SAMPLING_STEPS="${RTDIFF_ENCODING_SAMPLING_STEPS:-32}"
PARALLEL="${RTDIFF_ENCODING_PARALLEL:-2}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
DATA="$OUT/maze2d-umaze.hdf5"
mkdir -p "$OUT/models"

[ -f "$DATA" ] ||
  "$RTDIFF" dataset generate --env maze2d-umaze --steps 100000 --seed 0 --action-noise 0.5 \
    --out "$DATA" | tail -n 1

# One line per variant: train, synthesize, analyse (each step skipped when its output exists).
: > "$OUT/variant.cmds"
for v in $VARIANTS; do
  IFS=: read -r direction encoding weight seed <<< "$v"
  seed="${seed:-0}"
  name="$direction-$encoding-$weight"
  [ "$seed" = 0 ] || name="$name-seed$seed"
  horizon=32
  ood=""
  if [ "$direction" = transition ]; then horizon=1; ood="--no-ood --no-noise-control"; fi
  model="$OUT/models/$name"
  syn="$OUT/synthetic-$name.hdf5"
  cat >> "$OUT/variant.cmds" <<CMD
set -e; [ -f "$model/manifest.json" ] || "$RTDIFF" train --data "$DATA" --out "$model" --overwrite --direction $direction --horizon $horizon --state-encoding $encoding --reward-weight $weight --width 256 --depth 3 --steps $TRAIN_STEPS --seed $seed --threads 1 > "$OUT/train-$name.log" 2>&1; [ -f "$syn" ] || "$RTDIFF" synthesize --model "$model" --num-transitions 20000 --seed 1 --steps $SAMPLING_STEPS --threads 1 $ood --out "$syn" > "$syn.log" 2>&1; [ -s "$syn.json" ] || "$RTDIFF" analyze --model "$model" --data "$DATA" --synthetic "$syn" --json 2> "$syn.json.log" | tail -n 1 > "$syn.json"
CMD
done
xargs -P "$PARALLEL" -d '\n' -I{} bash -c '{}' < "$OUT/variant.cmds"

/usr/bin/python3 - "$OUT" $VARIANTS <<'PY' | tee "$OUT/table.md"
import json, os, sys
out, variants = sys.argv[1], sys.argv[2:]
import h5py, numpy as np
print("| direction | states | reward weight | train seed | model error median (mean) | "
      "step length / real | wall penetration | reward agrees with the env's | kept length | In2Out |")
print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for v in variants:
    direction, encoding, weight, *rest = v.split(":")
    seed = rest[0] if rest else "0"
    name = f"{direction}-{encoding}-{weight}" + ("" if seed == "0" else f"-seed{seed}")
    # Sparse umaze reward of each transition's s (the G cell is (1, 1)), against the model's.
    with h5py.File(os.path.join(out, f"synthetic-{name}.hdf5"), "r") as f:
        obs, reward = f["observations"][:, :2], f["rewards"][:]
    env_reward = np.linalg.norm(obs - np.array([1.0, 1.0]), axis=1) <= 0.5
    agree = float(np.mean((reward > 0.5) == env_reward))
    a = json.load(open(os.path.join(out, f"synthetic-{name}.hdf5.json")))
    t = a["transition_types"]
    in2out = f"{t['in2out']:.3f}" if t else "—"
    print(f"| {direction} | {encoding} | {weight} | {seed} | "
          f"{a['model_error_median']:.3g} ({a['model_error_mean']:.3g}) | "
          f"{a['step_length_ratio']:.2f} | {a['wall_penetration']:.3f} | {agree:.3f} | "
          f"{a['mean_length']:.2f} | {in2out} |")
PY
