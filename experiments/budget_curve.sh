#!/usr/bin/env bash
# The diffusion budget curve (docs/results.md "The budget curve"): reverse (RTDiff) and
# transition (SynthER-style) models trained at a few widths, depths and step counts on one
# maze2d-umaze dataset, each synthesizing 20,000 transitions that `rtdiff analyze` steps through
# MuJoCo. Plots the median and mean one-step model error and the step-length ratio (synthetic /
# real) against training minutes (OUT/budget_curve.png, copied to docs/images/ with --docs), and prints the
# table. Every model uses the default window encoding; one training thread each, PARALLEL at once.
#
#   bash experiments/budget_curve.sh [build_dir] [out_dir] [--docs]
#
# RTDIFF_BUDGET_CONFIGS  entries WIDTHxDEPTH:STEPS (default below); RTDIFF_BUDGET_DATA_STEPS
# (dataset rows, 1000000: the experiment's); RTDIFF_BUDGET_SAMPLING_STEPS (Heun steps, 128);
# RTDIFF_BUDGET_PARALLEL (2); RTDIFF_BUDGET_DIRECTIONS ("reverse transition").
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/budget_curve}"
DOCS="${3:-}"
CONFIGS="${RTDIFF_BUDGET_CONFIGS:-256x3:4000 256x3:8000 256x3:16000 256x3:32000 512x4:8000 512x4:16000 512x4:32000 512x4:64000}"
DATA_STEPS="${RTDIFF_BUDGET_DATA_STEPS:-1000000}"
SAMPLING_STEPS="${RTDIFF_BUDGET_SAMPLING_STEPS:-128}"
PARALLEL="${RTDIFF_BUDGET_PARALLEL:-2}"
DIRECTIONS="${RTDIFF_BUDGET_DIRECTIONS:-reverse transition}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
DATA="$OUT/maze2d-umaze.hdf5"
mkdir -p "$OUT/models"

[ -f "$DATA" ] ||
  "$RTDIFF" dataset generate --env maze2d-umaze --steps "$DATA_STEPS" --seed 0 --action-noise 0.5 \
    --out "$DATA" | tail -n 1

# Longest first, so the slow runs do not end up alone at the end.
: > "$OUT/runs.cmds"
for c in $CONFIGS; do
  for direction in $DIRECTIONS; do
    echo "${c#*:} $direction $c"
  done
done | sort -rn | while read -r _ direction c; do
  size="${c%%:*}" steps="${c#*:}"
  width="${size%x*}" depth="${size#*x}"
  name="$direction-w$width-d$depth-s$steps"
  model="$OUT/models/$name"
  syn="$OUT/synthetic-$name.hdf5"
  horizon=32 extra=""
  if [ "$direction" = transition ]; then horizon=1; extra="--no-ood --no-noise-control"; fi
  cat >> "$OUT/runs.cmds" <<CMD
set -e; [ -f "$model/manifest.json" ] || "$RTDIFF" train --data "$DATA" --out "$model" --overwrite --direction $direction --horizon $horizon --width $width --depth $depth --steps $steps --batch 256 --seed 0 --threads 1 > "$OUT/train-$name.log" 2>&1; [ -f "$syn" ] || "$RTDIFF" synthesize --model "$model" --num-transitions 20000 --seed 1 --steps $SAMPLING_STEPS --threads 1 $extra --out "$syn" > "$syn.log" 2>&1; [ -s "$syn.json" ] || "$RTDIFF" analyze --model "$model" --data "$DATA" --synthetic "$syn" --json 2> "$syn.json.log" | tail -n 1 > "$syn.json"
CMD
done
xargs -P "$PARALLEL" -d '\n' -I{} bash -c '{}' < "$OUT/runs.cmds"

/usr/bin/python3 - "$OUT" "$DOCS" "$CONFIGS" "$DIRECTIONS" <<'PY'
import json, os, shutil, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
out, docs, configs, directions = sys.argv[1], sys.argv[2], sys.argv[3].split(), sys.argv[4].split()
rows = []
for c in configs:
    size, steps = c.split(":")
    width, depth = size.split("x")
    for d in directions:
        name = f"{d}-w{width}-d{depth}-s{steps}"
        a = json.load(open(os.path.join(out, f"synthetic-{name}.hdf5.json")))
        m = json.load(open(os.path.join(out, "models", name, "manifest.json")))
        rows.append(dict(direction=d, width=int(width), depth=int(depth), steps=int(steps),
                         minutes=m["training"]["seconds"] / 60, median=a["model_error_median"],
                         mean=a["model_error_mean"], step=a["step_length_ratio"],
                         wall=a["wall_penetration"], length=a["mean_length"]))
json.dump(rows, open(os.path.join(out, "budget_curve.json"), "w"), indent=1)
fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
markers = {"reverse": "o", "transition": "s", "forward": "^"}
for d in directions:
    for size in sorted({(r["width"], r["depth"]) for r in rows}):
        pts = sorted((r for r in rows if r["direction"] == d and (r["width"], r["depth"]) == size),
                     key=lambda r: r["minutes"])
        if not pts:
            continue
        label = f"{d} W{size[0]} D{size[1]}"
        axes[0].plot([p["minutes"] for p in pts], [p["median"] for p in pts],
                     marker=markers.get(d, "x"), label=label)
        axes[1].plot([p["minutes"] for p in pts], [p["mean"] for p in pts],
                     marker=markers.get(d, "x"), label=label)
        axes[2].plot([p["minutes"] for p in pts], [p["step"] for p in pts],
                     marker=markers.get(d, "x"), label=label)
for ax, what in ((axes[0], "median"), (axes[1], "mean")):
    ax.set_yscale("log")
    ax.set_ylabel(f"{what} one-step model error ‖T(s,a) − s′‖²")
axes[2].axhspan(0.75, 1.25, color="green", alpha=0.1, label="within 25% of real")
axes[2].axhline(1.0, color="gray", lw=0.8)
axes[2].set_ylabel("mean step length, synthetic / real")
for ax in axes:
    ax.set_xlabel("training minutes (one thread, this machine)")
    ax.grid(alpha=0.3)
axes[2].legend(fontsize=7)
fig.suptitle("maze2d-umaze: model quality against diffusion training budget")
fig.tight_layout()
png = os.path.join(out, "budget_curve.png")
fig.savefig(png, dpi=110)
if docs == "--docs":
    shutil.copy(png, "docs/images/budget_curve.png")
print("| direction | W | depth | steps | training min | model error median (mean) | "
      "step length / real | wall penetration | kept length |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for r in sorted(rows, key=lambda r: (r["direction"], r["width"], r["steps"])):
    print(f"| {r['direction']} | {r['width']} | {r['depth']} | {r['steps']:,} | "
          f"{r['minutes']:.1f} | {r['median']:.3g} ({r['mean']:.3g}) | {r['step']:.2f} | "
          f"{r['wall']:.3f} | {r['length']:.2f} |")
PY
