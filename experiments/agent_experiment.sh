#!/usr/bin/env bash
# The paper's Maze2D experiment: TD3+BC and IQL trained on the real dataset
# alone and with each kind of synthetic data, on the same dataset, the same diffusion budget and
# the same synthetic count, several seeds each. Writes the tables into docs/results.md (between
# the "agent-experiment" markers) and every artefact under out_dir. Resumable: a re-run skips
# every dataset, model, file and RL run that exists, so it can run in several sittings; the table
# says how many runs of the plan are done.
#
#   bash experiments/agent_experiment.sh [build_dir] [out_dir] [results_md]
#
# Conditions (RTDIFF_EXP_CONDITIONS; each a synthetic file shared by every algorithm and seed):
#   none            the real dataset only
#   transition      SynthER-style: a transition-level model, no detector, i.i.d. noise
#   forward         ATraDiff-style forward trajectories (horizon 32), no detector
#   forward+det     the same model, cut by the OOD detector
#   rtdiff          RTDiff: reverse trajectories (horizon 32), detector, noise control
#   rtdiff-sim      DIAGNOSTIC, not the paper's method: rtdiff's (s, a) with s' from MuJoCo and r
#                   from the env (`rtdiff dataset resimulate`)
# and, for isolating causes (one run per candidate), not in the default list:
#   rtdiff-envr     rtdiff with `--rewards env`
#   rtdiff-share25  rtdiff's file at synthetic share 0.25 instead of 0.5
#   rtdiff-dism1    rtdiff cut at dis_M 1.0 instead of 1.5 (shorter trajectories)
#
# Budget (environment variables; defaults: docs/results.md "The budget curve"):
#   RTDIFF_EXP_ENVS            "maze2d-umaze maze2d-medium"
#   RTDIFF_EXP_DATA_STEPS      dataset rows per env (default 1000000; D4RL: 1M umaze, 2M medium)
#   RTDIFF_EXP_DIFFUSION_STEPS 32000    optimiser steps of every diffusion model
#   RTDIFF_EXP_WIDTH / _DEPTH  512 / 4  denoiser size of every diffusion model
#   RTDIFF_EXP_SYNTHETIC       100000   synthetic transitions per condition
#   RTDIFF_EXP_UPDATES         50000    RL updates per run (CORL: 1M)
#   RTDIFF_EXP_EVAL_EVERY      5000     RL evaluation interval
#   RTDIFF_EXP_EVAL_EPISODES   50       episodes per evaluation (the final one included)
#   RTDIFF_EXP_SEEDS           "0 1 2"
#   RTDIFF_EXP_ALGOS           "td3bc iql"
#   RTDIFF_EXP_SHARE           0.5      synthetic share of every batch (rtdiff-share25: 0.25)
#   RTDIFF_EXP_PARALLEL        2        RL runs, syntheses and analyses at once (one thread each)
#   RTDIFF_EXP_TRAIN_PARALLEL  1        diffusion trainings at once: two W512 D4 trainings side by
#                                       side ran at 11.9 steps/s each, one alone at 29.5, so
#                                       serial is 1.2x faster in total (memory bandwidth)
#   RTDIFF_EXP_TABLE_ONLY      1 = only rebuild the tables from what exists
#   RTDIFF_EXP_TABLE           name of a second table (own markers in results_md, own summary
#                              file), for a run over other conditions, e.g. the isolating ones:
#     RTDIFF_EXP_TABLE=isolation RTDIFF_EXP_ENVS=maze2d-umaze RTDIFF_EXP_ALGOS=iql \
#     RTDIFF_EXP_CONDITIONS="none rtdiff rtdiff-envr rtdiff-share25 rtdiff-dism1" \
#     bash experiments/agent_experiment.sh build out/agent_experiment
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/agent_experiment}"
RESULTS_MD="${3:-docs/results.md}"
ENVS="${RTDIFF_EXP_ENVS:-maze2d-umaze maze2d-medium}"
DATA_STEPS="${RTDIFF_EXP_DATA_STEPS:-1000000}"
DIFFUSION_STEPS="${RTDIFF_EXP_DIFFUSION_STEPS:-32000}"
WIDTH="${RTDIFF_EXP_WIDTH:-512}"
DEPTH="${RTDIFF_EXP_DEPTH:-4}"
SYNTHETIC="${RTDIFF_EXP_SYNTHETIC:-100000}"
UPDATES="${RTDIFF_EXP_UPDATES:-50000}"
EVAL_EVERY="${RTDIFF_EXP_EVAL_EVERY:-5000}"
EVAL_EPISODES="${RTDIFF_EXP_EVAL_EPISODES:-50}"
SEEDS="${RTDIFF_EXP_SEEDS:-0 1 2}"
ALGOS="${RTDIFF_EXP_ALGOS:-td3bc iql}"
PARALLEL="${RTDIFF_EXP_PARALLEL:-2}"
TRAIN_PARALLEL="${RTDIFF_EXP_TRAIN_PARALLEL:-1}"
CONDITIONS="${RTDIFF_EXP_CONDITIONS:-none transition forward forward+det rtdiff rtdiff-sim}"
TABLE_ONLY="${RTDIFF_EXP_TABLE_ONLY:-0}"
TABLE="${RTDIFF_EXP_TABLE:-}"
SHARE="${RTDIFF_EXP_SHARE:-0.5}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
mkdir -p "$OUT"
touch "$OUT/phases.txt"  # appended per phase; a re-run that skips finished work keeps the max

# Per condition: the model it samples, its synthesize flags, its RL flags, and the file it reads
# (rtdiff-share25 reuses rtdiff's file; rtdiff-sim is derived from it).
cond_model() {
  case "$1" in
    none) echo "" ;;
    transition) echo transition ;;
    forward | forward+det) echo forward ;;
    *) echo reverse ;;
  esac
}
cond_synth_flags() {
  case "$1" in
    transition | forward) echo "--no-ood --no-noise-control" ;;
    forward+det) echo "--no-noise-control" ;;
    rtdiff-envr) echo "--rewards env" ;;
    rtdiff-dism1) echo "--dis-m 1.0" ;;
    *) echo "" ;;
  esac
}
# The share is passed explicitly: the tables were measured at SHARE (0.5, SynthER's), which is no
# longer the trainer's default (0.25 since the confirmation table).
cond_agent_flags() { [ "$1" = rtdiff-share25 ] && echo "--synthetic-ratio 0.25" || echo "--synthetic-ratio $SHARE"; }
cond_file() {
  local env="$1" cond="$2"
  [ "$cond" = rtdiff-share25 ] && cond=rtdiff
  echo "$OUT/$env/synthetic-$cond.hdf5"
}

# Runs the commands in file $1, ${2:-$PARALLEL} at a time; fails if any fails.
run_parallel() {
  xargs -P "${2:-$PARALLEL}" -d '\n' -I{} bash -c '{}' < "$1"
}
phase() {  # phase NAME START_EPOCH
  echo "$1 $(( $(date +%s) - $2 ))" >> "$OUT/phases.txt"
}

if [ "$TABLE_ONLY" != 1 ]; then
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
  for model in $(for c in $CONDITIONS; do cond_model "$c"; done | sort -u); do
    dir="$OUT/$env/models/$model"
    [ -f "$dir/manifest.json" ] && continue
    horizon=32
    [ "$model" = transition ] && horizon=1
    echo "\"$RTDIFF\" train --data \"$OUT/$env/data.hdf5\" --out \"$dir\" --overwrite --direction $model --horizon $horizon --width $WIDTH --depth $DEPTH --steps $DIFFUSION_STEPS --batch 256 --seed 0 --threads 1 > \"$OUT/$env/train-$model.log\" 2>&1" >> "$OUT/train.cmds"
  done
done
run_parallel "$OUT/train.cmds" "$TRAIN_PARALLEL"
phase diffusion_training "$t0"

t0=$(date +%s)
echo "== 3. Synthetic data ($SYNTHETIC transitions per condition)"
: > "$OUT/synth.cmds"
for env in $ENVS; do
  for cond in $CONDITIONS; do
    case "$cond" in none | rtdiff-share25 | rtdiff-sim) continue ;; esac
    file="$(cond_file "$env" "$cond")"
    [ -f "$file" ] && continue
    echo "\"$RTDIFF\" synthesize --model \"$OUT/$env/models/$(cond_model "$cond")\" --num-transitions $SYNTHETIC --seed 1 --threads 1 $(cond_synth_flags "$cond") --out \"$file\" > \"$file.log\" 2>&1" >> "$OUT/synth.cmds"
  done
done
run_parallel "$OUT/synth.cmds"
for env in $ENVS; do
  sim="$(cond_file "$env" rtdiff-sim)"
  if [[ " $CONDITIONS " == *" rtdiff-sim "* ]] && [ ! -f "$sim" ]; then
    "$RTDIFF" dataset resimulate --synthetic "$(cond_file "$env" rtdiff)" --out "$sim" | tail -n 1
  fi
done
phase synthesis "$t0"

t0=$(date +%s)
echo "== 3b. Synthetic data quality (rtdiff analyze: MuJoCo one-step model error, step length, transition types)"
: > "$OUT/analyze.cmds"
for env in $ENVS; do
  for cond in $CONDITIONS; do
    case "$cond" in none | rtdiff-share25) continue ;; esac
    json="$OUT/$env/analysis-$cond.json"
    [ -s "$json" ] && continue
    echo "set -o pipefail; \"$RTDIFF\" analyze --model \"$OUT/$env/models/$(cond_model "$cond")\" --data \"$OUT/$env/data.hdf5\" --synthetic \"$(cond_file "$env" "$cond")\" --json 2> \"$json.log\" | tail -n 1 > \"$json\"" >> "$OUT/analyze.cmds"
  done
done
run_parallel "$OUT/analyze.cmds"
phase synthetic_analysis "$t0"

t0=$(date +%s)
echo "== 4. RL runs ($UPDATES updates, eval every $EVAL_EVERY with $EVAL_EPISODES episodes)"
# Seed-major, so a partial run of the script has every cell at a lower seed count.
: > "$OUT/agent.cmds"
for seed in $SEEDS; do
  for env in $ENVS; do
    for algo in $ALGOS; do
      for cond in $CONDITIONS; do
        run="$OUT/$env/runs/$algo-$cond-$seed"
        [ -f "$run/report.json" ] && continue
        extra=""
        [ "$cond" != none ] && extra="--synthetic \"$(cond_file "$env" "$cond")\" $(cond_agent_flags "$cond")"
        echo "\"$RTDIFF\" agent train --algo $algo --data \"$OUT/$env/data.hdf5\" $extra --steps $UPDATES --eval-every $EVAL_EVERY --eval-episodes $EVAL_EPISODES --seed $seed --out \"$run\" > \"$run.log\" 2>&1" >> "$OUT/agent.cmds"
        mkdir -p "$OUT/$env/runs"
      done
    done
  done
done
run_parallel "$OUT/agent.cmds"
phase rl_runs "$t0"
fi

echo "== 5. Tables -> $RESULTS_MD"
/usr/bin/python3 - "$OUT" "$RESULTS_MD" "$TABLE" "$ENVS" "$ALGOS" "$CONDITIONS" "$SEEDS" <<PY
import json, math, os, random, sys
out, md, table = sys.argv[1:4]
envs, algos, conds, seeds = [a.split() for a in sys.argv[4:]]
marker = "agent-experiment" + (f"-{table}" if table else "")
title = "Offline RL on real + synthetic data" + (f": {table}" if table else "")
budget = dict(data_steps=$DATA_STEPS, diffusion_steps=$DIFFUSION_STEPS, width=$WIDTH, depth=$DEPTH,
              synthetic=$SYNTHETIC, updates=$UPDATES, eval_every=$EVAL_EVERY,
              eval_episodes=$EVAL_EPISODES, parallel=$PARALLEL, share=$SHARE)
phases = {}
for l in open(os.path.join(out, "phases.txt")):
    k, v = l.split()
    phases[k] = max(phases.get(k, 0), int(v))
def mean(xs):
    return sum(xs) / len(xs)
def std(xs):
    m = mean(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
def bootstrap_diff(a, b, n=10000, seed=0):
    """95% percentile interval of mean(a) − mean(b), resampling each group's seeds."""
    rng = random.Random(seed)
    diffs = sorted(mean(rng.choices(a, k=len(a))) - mean(rng.choices(b, k=len(b))) for _ in range(n))
    return diffs[int(0.025 * n)], diffs[int(0.975 * n) - 1]
runs, ups, planned, done = {}, [], 0, 0
for env in envs:
    for algo in algos:
        for cond in conds:
            reps = []
            for s in seeds:
                planned += 1
                path = os.path.join(out, env, "runs", f"{algo}-{cond}-{s}", "report.json")
                if os.path.exists(path):
                    reps.append(json.load(open(path)))
            done += len(reps)
            runs[(env, algo, cond)] = reps
            ups += [r["updates_per_s"] for r in reps]
def finals(env, algo, cond):
    return [r["final_score"] for r in runs[(env, algo, cond)]]
def last3(env, algo, cond):
    return [mean([p["normalized_score"] for p in r["curve"][-3:]]) for r in runs[(env, algo, cond)]]
names = {"none": "no augmentation", "transition": "transition-level (SynthER-style)",
         "forward": "forward trajectories (ATraDiff-style)", "forward+det": "forward + detector",
         "rtdiff": "RTDiff (reverse + detector + noise control)",
         "rtdiff-sim": "*diagnostic:* RTDiff, simulator-corrected s′ and r",
         "rtdiff-envr": "RTDiff, \`--rewards env\`", "rtdiff-share25": "RTDiff, synthetic share 0.25",
         "rtdiff-dism1": "RTDiff, dis_M 1.0"}
state = "complete" if done == planned else f"PARTIAL: {done} of {planned} runs done"
lines = [f"<!-- {marker}:begin (written by experiments/agent_experiment.sh; edits here are replaced) -->",
         "", f"### {title} (issue{'' if table else 's 6 and'} 11)", "",
         f"State: **{state}**. D4RL normalized score of the last evaluation ({budget['eval_episodes']} "
         "episodes), mean ± std over the seeds done (n); *last 3*: the mean of the last three "
         "evaluations; *Δ*: the difference of the final means from no augmentation, with a 95% "
         "bootstrap interval (seeds resampled within each condition, 10,000 draws).", ""]
for env in envs:
    head = "| synthetic data |"
    rule = "| --- |"
    for a in algos:
        an = "IQL" if a == "iql" else "TD3+BC"
        head += f" {an} final | {an} last 3 | {an} Δ [95% CI] |"
        rule += " ---: | ---: | ---: |"
    lines += [f"**{env}**", "", head, rule]
    for cond in conds:
        row = f"| {names.get(cond, cond)} |"
        for algo in algos:
            f, l3 = finals(env, algo, cond), last3(env, algo, cond)
            if not f:
                row += " — | — | — |"
                continue
            row += f" {mean(f):.1f} ± {std(f):.1f} (n={len(f)}) | {mean(l3):.1f} |"
            base = finals(env, algo, "none")
            if cond == "none" or not base:
                row += " |"
            elif len(f) < 2 or len(base) < 2:  # one seed: no interval to speak of
                row += f" {mean(f) - mean(base):+.1f} [n/a, one seed] |"
            else:
                lo, hi = bootstrap_diff(f, base)
                row += f" {mean(f) - mean(base):+.1f} [{lo:+.1f}, {hi:+.1f}] |"
        lines.append(row)
    lines.append("")
lines += ["The synthetic data itself (\`rtdiff analyze\` on each condition's file; model error = "
          "‖T(s, a) − s′‖² with MuJoCo's T over the four state dims, a real transition's is ~1e-13; "
          "step length = mean ‖s′_xy − s_xy‖ over the dataset's):", "",
          "| env | synthetic data | mean length | model error median (mean) | step length / real | In2Out |",
          "| --- | --- | ---: | ---: | ---: | ---: |"]
for env in envs:
    for cond in conds:
        path = os.path.join(out, env, f"analysis-{cond}.json")
        if cond in ("none", "rtdiff-share25") or not os.path.exists(path):
            continue
        a = json.load(open(path))
        t = a["transition_types"]
        lines.append(f"| {env} | {names.get(cond, cond)} | {a['mean_length']:.2f} | "
                     f"{a['model_error_median']:.3g} ({a['model_error_mean']:.3g}) | "
                     f"{a['step_length_ratio']:.2f} | {t['in2out']:.3f} |")
lines += ["", "Best evaluation during the run (mean over seeds), for reference:", ""]
for env in envs:
    lines.append(f"- {env}: " + "; ".join(
        f"{algo} {cond} {mean([r['best_score'] for r in runs[(env, algo, cond)]]):.1f}"
        for algo in algos for cond in conds if runs[(env, algo, cond)]))
rl_time = (f"RL runs {sum(r['wall_seconds'] for reps in runs.values() for r in reps) / 3600:.1f} h "
           f"summed over the {done} runs done ({budget['parallel']} at once)")
if table:  # a second table over the main one's models and files: its budgets are those
    lines += ["", f"Budgets: the main table's. {rl_time}."]
else:
    train_minutes = {}
    for env in envs:
        for model in ("transition", "forward", "reverse"):
            p = os.path.join(out, env, "models", model, "manifest.json")
            if os.path.exists(p):
                train_minutes[f"{env} {model}"] = json.load(open(p))["training"]["seconds"] / 60
    lines += ["", "Budgets (one run of the script on this 2-core machine):", "",
              f"- dataset: {budget['data_steps']:,} rows per env (D4RL procedure, action noise 0.5, rewards for the evaluation goal)",
              f"- diffusion: every model W{budget['width']} depth {budget['depth']}, {budget['diffusion_steps']:,} steps at batch 256, "
              "the default window encoding (transition model horizon 1, trajectory models horizon 32); training minutes "
              + ", ".join(f"{k} {v:.0f}" for k, v in train_minutes.items()),
              f"- synthetic: {budget['synthetic']:,} transitions per condition, synthetic share {budget['share']} of every batch of 256 unless the row says otherwise",
              f"- RL: {budget['updates']:,} updates per run (CORL: 1,000,000), evaluation every {budget['eval_every']:,} updates "
              f"with {budget['eval_episodes']} episodes; {budget['parallel']} runs at once"
              + (f", {mean(ups):.0f} updates/s per run on average" if ups else ""),
              # A phase's time is the longest sitting that ran it (0 = every sitting found it done);
              # RL runs span sittings, so their time is the sum of the runs' own wall times.
              "- wall time: " + ", ".join(f"{k.replace('_', ' ')} {int(v) // 60} min {int(v) % 60} s"
                                          for k, v in phases.items() if k != "rl_runs" and v > 0)
              + (f"; {rl_time}" if done else "")]
end_tag = f"<!-- {marker}:end -->"
lines += ["", end_tag]
block = "\n".join(lines) + "\n"
text = open(md).read() if os.path.exists(md) else ""
begin, end = text.find(f"<!-- {marker}:begin"), text.find(end_tag)
if begin >= 0 and end > begin:
    text = text[:begin] + block + text[end + len(end_tag) + 1:]
else:
    text = text.rstrip("\n") + "\n\n" + block
open(md, "w").write(text)
summary = {"budget": budget, "phases": phases, "state": state,
           "cells": {"/".join(k): {"final": finals(*k), "last3": last3(*k)} for k in runs}}
json.dump(summary, open(os.path.join(out, f"summary{'-' + table if table else ''}.json"), "w"), indent=1)
print(block)
PY
