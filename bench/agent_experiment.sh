#!/usr/bin/env bash
# The paper's Maze2D experiment (issue 6): TD3+BC and IQL trained on the real dataset alone and
# with four kinds of synthetic data, on the same dataset, the same diffusion budget and the same
# synthetic count, several seeds each. Writes the table into docs/results.md (between the
# "agent-experiment" markers) and every artefact under out_dir.
#
#   bash bench/agent_experiment.sh [build_dir] [out_dir] [results_md]
#
# Conditions (each a synthetic file shared by every algorithm and seed of an env):
#   none         the real dataset only
#   transition   SynthER-style: a transition-level model (one (s, a, r, s') per sample), no
#                detector, i.i.d. noise
#   forward      ATraDiff-style forward trajectories (horizon 32) from dataset states, no detector
#   forward+det  the same model, cut by the OOD detector
#   rtdiff       RTDiff: reverse trajectories (horizon 32), detector, noise control
#
# Budget (environment variables; defaults sized for a 2-core machine, ~75 min):
#   RTDIFF_EXP_ENVS            "maze2d-umaze maze2d-medium"
#   RTDIFF_EXP_DATA_STEPS      dataset rows per env (default 1000000; D4RL: 1M umaze, 2M medium)
#   RTDIFF_EXP_DIFFUSION_STEPS 16000    optimiser steps of every diffusion model
#   RTDIFF_EXP_WIDTH / _DEPTH  256 / 3  denoiser size of every diffusion model
#   RTDIFF_EXP_SYNTHETIC       100000   synthetic transitions per condition
#   RTDIFF_EXP_UPDATES         15000    RL updates per run (CORL: 1M)
#   RTDIFF_EXP_EVAL_EVERY      2500     RL evaluation interval
#   RTDIFF_EXP_EVAL_EPISODES   20       episodes per evaluation
#   RTDIFF_EXP_SEEDS           "0 1 2"
#   RTDIFF_EXP_ALGOS           "td3bc iql"
#   RTDIFF_EXP_PARALLEL        2        runs at once (one compute thread each)
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/agent_experiment}"
RESULTS_MD="${3:-docs/results.md}"
ENVS="${RTDIFF_EXP_ENVS:-maze2d-umaze maze2d-medium}"
DATA_STEPS="${RTDIFF_EXP_DATA_STEPS:-1000000}"
DIFFUSION_STEPS="${RTDIFF_EXP_DIFFUSION_STEPS:-16000}"
WIDTH="${RTDIFF_EXP_WIDTH:-256}"
DEPTH="${RTDIFF_EXP_DEPTH:-3}"
SYNTHETIC="${RTDIFF_EXP_SYNTHETIC:-100000}"
UPDATES="${RTDIFF_EXP_UPDATES:-15000}"
EVAL_EVERY="${RTDIFF_EXP_EVAL_EVERY:-2500}"
EVAL_EPISODES="${RTDIFF_EXP_EVAL_EPISODES:-20}"
SEEDS="${RTDIFF_EXP_SEEDS:-0 1 2}"
ALGOS="${RTDIFF_EXP_ALGOS:-td3bc iql}"
PARALLEL="${RTDIFF_EXP_PARALLEL:-2}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
CONDITIONS="none transition forward forward+det rtdiff"
mkdir -p "$OUT"
touch "$OUT/phases.txt"  # appended per phase; a re-run that skips finished work keeps the max

# Runs the commands in file $1, $PARALLEL at a time; fails if any fails.
run_parallel() {
  xargs -P "$PARALLEL" -d '\n' -I{} bash -c '{}' < "$1"
}
phase() {  # phase NAME START_EPOCH
  echo "$1 $(( $(date +%s) - $2 ))" >> "$OUT/phases.txt"
}

t0=$(date +%s)
echo "== 1. Datasets ($DATA_STEPS rows each, D4RL's procedure, action noise 0.5)"
for env in $ENVS; do
  [ -f "$OUT/$env/data.hdf5" ] && continue
  mkdir -p "$OUT/$env"
  "$RTDIFF" dataset generate --env "$env" --steps "$DATA_STEPS" --seed 0 --action-noise 0.5 \
    --out "$OUT/$env/data.hdf5" | tail -n 1
done
phase datasets "$t0"

t0=$(date +%s)
echo "== 2. Diffusion models (W$WIDTH depth $DEPTH, $DIFFUSION_STEPS steps, batch 256, 1 thread each)"
: > "$OUT/train.cmds"
for env in $ENVS; do
  for spec in "transition transition 1" "forward forward 32" "reverse reverse 32"; do
    set -- $spec
    dir="$OUT/$env/models/$1"
    [ -f "$dir/manifest.json" ] && continue
    echo "\"$RTDIFF\" train --data \"$OUT/$env/data.hdf5\" --out \"$dir\" --overwrite --direction $2 --horizon $3 --width $WIDTH --depth $DEPTH --steps $DIFFUSION_STEPS --batch 256 --seed 0 --threads 1 > \"$OUT/$env/train-$1.log\" 2>&1" >> "$OUT/train.cmds"
  done
done
run_parallel "$OUT/train.cmds"
phase diffusion_training "$t0"

t0=$(date +%s)
echo "== 3. Synthetic data ($SYNTHETIC transitions per condition)"
: > "$OUT/synth.cmds"
for env in $ENVS; do
  for spec in "transition transition --no-ood --no-noise-control" \
              "forward forward --no-ood --no-noise-control" \
              "forward+det forward --no-noise-control" \
              "rtdiff reverse"; do
    set -- $spec
    cond="$1" model="$2"
    shift 2
    file="$OUT/$env/synthetic-$cond.hdf5"
    [ -f "$file" ] && continue
    echo "\"$RTDIFF\" synthesize --model \"$OUT/$env/models/$model\" --num-transitions $SYNTHETIC --seed 1 --threads 1 $* --out \"$file\" > \"$file.log\" 2>&1" >> "$OUT/synth.cmds"
  done
done
run_parallel "$OUT/synth.cmds"
phase synthesis "$t0"

t0=$(date +%s)
echo "== 3b. Synthetic data quality (rtdiff analyze: MuJoCo one-step model error, transition types)"
: > "$OUT/analyze.cmds"
for env in $ENVS; do
  for spec in "transition transition" "forward forward" "forward+det forward" "rtdiff reverse"; do
    set -- $spec
    json="$OUT/$env/analysis-$1.json"
    [ -s "$json" ] && continue
    echo "set -o pipefail; \"$RTDIFF\" analyze --model \"$OUT/$env/models/$2\" --data \"$OUT/$env/data.hdf5\" --synthetic \"$OUT/$env/synthetic-$1.hdf5\" --json 2> \"$json.log\" | tail -n 1 > \"$json\"" >> "$OUT/analyze.cmds"
  done
done
run_parallel "$OUT/analyze.cmds"
phase synthetic_analysis "$t0"

t0=$(date +%s)
echo "== 4. RL runs ($UPDATES updates, eval every $EVAL_EVERY with $EVAL_EPISODES episodes)"
: > "$OUT/agent.cmds"
for seed in $SEEDS; do
  for env in $ENVS; do
    for algo in $ALGOS; do
      for cond in $CONDITIONS; do
        run="$OUT/$env/runs/$algo-$cond-$seed"
        [ -f "$run/report.json" ] && continue
        extra=""
        [ "$cond" != none ] && extra="--synthetic \"$OUT/$env/synthetic-$cond.hdf5\""
        echo "\"$RTDIFF\" agent train --algo $algo --data \"$OUT/$env/data.hdf5\" $extra --steps $UPDATES --eval-every $EVAL_EVERY --eval-episodes $EVAL_EPISODES --seed $seed --out \"$run\" > \"$run.log\" 2>&1" >> "$OUT/agent.cmds"
        mkdir -p "$OUT/$env/runs"
      done
    done
  done
done
run_parallel "$OUT/agent.cmds"
phase rl_runs "$t0"

echo "== 5. Table -> $RESULTS_MD"
/usr/bin/python3 - "$OUT" "$RESULTS_MD" "$ENVS" "$ALGOS" "$CONDITIONS" "$SEEDS" <<PY
import glob, json, math, os, sys
out, md, envs, algos, conds, seeds = sys.argv[1], sys.argv[2], *[a.split() for a in sys.argv[3:]]
budget = dict(data_steps=$DATA_STEPS, diffusion_steps=$DIFFUSION_STEPS, width=$WIDTH, depth=$DEPTH,
              synthetic=$SYNTHETIC, updates=$UPDATES, eval_every=$EVAL_EVERY,
              eval_episodes=$EVAL_EPISODES, parallel=$PARALLEL)
phases = {}
for l in open(os.path.join(out, "phases.txt")):
    k, v = l.split()
    phases[k] = max(phases.get(k, 0), int(v))
def stats(xs):
    m = sum(xs) / len(xs)
    s = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
    return m, s
cells, ups = {}, []
for env in envs:
    for algo in algos:
        for cond in conds:
            reps = [json.load(open(os.path.join(out, env, "runs", f"{algo}-{cond}-{s}", "report.json")))
                    for s in seeds]
            cells[(env, algo, cond)] = dict(final=stats([r["final_score"] for r in reps]),
                                            best=stats([r["best_score"] for r in reps]),
                                            n=len(reps))
            ups += [r["updates_per_s"] for r in reps]
names = {"none": "no augmentation", "transition": "transition-level (SynthER-style)",
         "forward": "forward trajectories (ATraDiff-style)", "forward+det": "forward + detector",
         "rtdiff": "RTDiff (reverse + detector + noise control)"}
lines = ["<!-- agent-experiment:begin (written by bench/agent_experiment.sh; edits here are replaced) -->",
         "", "### Offline RL on real + synthetic data (issue 6)", "",
         "Final D4RL normalized score (last evaluation), mean ± std over seeds "
         f"{', '.join(seeds)}; in brackets the change over no augmentation in points and in percent "
         "(the paper reports the relative increase).", ""]
for env in envs:
    lines += [f"**{env}**", "", "| synthetic data | " + " | ".join(f"{a.upper() if a=='iql' else 'TD3+BC'}" for a in algos) + " |",
              "| --- |" + " ---: |" * len(algos)]
    for cond in conds:
        row = f"| {names[cond]} |"
        for algo in algos:
            m, s = cells[(env, algo, cond)]["final"]
            if cond == "none":
                row += f" {m:.1f} ± {s:.1f} |"
            else:
                base = cells[(env, algo, "none")]["final"][0]
                rel = f"{100 * (m - base) / abs(base):+.0f}%" if abs(base) > 1e-9 else "n/a"
                row += f" {m:.1f} ± {s:.1f} ({m - base:+.1f}, {rel}) |"
        lines.append(row)
    lines.append("")
lines += ["The synthetic data itself (rtdiff analyze on each condition's file; model error = "
          "‖T(s, a) − s'‖ with MuJoCo's T, over all four state dims; a real transition's is 0; "
          "dataset steps move the position by 0.03 on average):", "",
          "| env | synthetic data | mean length | model error mean (median) | mean ‖Δxy‖ per step | In2Out |",
          "| --- | --- | ---: | ---: | ---: | ---: |"]
for env in envs:
    import h5py, numpy as np
    for cond in conds:
        if cond == "none":
            continue
        a = json.load(open(os.path.join(out, env, f"analysis-{cond}.json")))
        with h5py.File(os.path.join(out, env, f"synthetic-{cond}.hdf5"), "r") as f:
            step = float(np.linalg.norm(f["next_observations"][:, :2] - f["observations"][:, :2], axis=1).mean())
        lines.append(f"| {env} | {names[cond]} | {a['mean_length']:.2f} | {a['model_error_mean']:.3f} "
                     f"({a['model_error_median']:.3f}) | {step:.3f} | {a['transition_types']['in2out']:.3f} |")
    with h5py.File(os.path.join(out, env, "data.hdf5"), "r") as f:
        o = f["observations"][:, :2]
        real_step = float(np.linalg.norm(o[1:] - o[:-1], axis=1).mean())
    lines.append(f"| {env} | (real data) | | 0 | {real_step:.3f} | |")
lines += ["", "Best evaluation during the run (mean ± std), for reference:", ""]
for env in envs:
    lines.append(f"- {env}: " + "; ".join(
        f"{algo} {cond} {cells[(env, algo, cond)]['best'][0]:.1f} ± {cells[(env, algo, cond)]['best'][1]:.1f}"
        for algo in algos for cond in conds))
lines += ["", "Budgets (one run of the script on this 2-core machine):", "",
          f"- dataset: {budget['data_steps']:,} rows per env (D4RL procedure, action noise 0.5, rewards for the evaluation goal)",
          f"- diffusion: every model W{budget['width']} depth {budget['depth']}, {budget['diffusion_steps']:,} steps at batch 256 "
          "(transition model horizon 1, trajectory models horizon 32)",
          f"- synthetic: {budget['synthetic']:,} transitions per condition, synthetic share 0.5 of every batch of 256",
          f"- RL: {budget['updates']:,} updates per run (CORL: 1,000,000), evaluation every {budget['eval_every']:,} updates "
          f"with {budget['eval_episodes']} episodes; {budget['parallel']} runs at once, "
          f"{sum(ups) / len(ups):.0f} updates/s per run on average",
          "- wall time: " + ", ".join(f"{k.replace('_', ' ')} {int(v) // 60} min {int(v) % 60} s" for k, v in phases.items()),
          "", "<!-- agent-experiment:end -->"]
block = "\n".join(lines) + "\n"
text = open(md).read() if os.path.exists(md) else ""
begin, end = text.find("<!-- agent-experiment:begin"), text.find("<!-- agent-experiment:end -->")
if begin >= 0 and end > begin:
    text = text[:begin] + block + text[end + len("<!-- agent-experiment:end -->\n"):]
else:
    text = text.rstrip("\n") + "\n\n" + block
open(md, "w").write(text)
json.dump({"budget": budget, "phases": phases,
           "cells": {"/".join(k): v for k, v in cells.items()}}, open(os.path.join(out, "summary.json"), "w"), indent=1)
print(block)
PY
