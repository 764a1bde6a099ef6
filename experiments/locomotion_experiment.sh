#!/usr/bin/env bash
# The locomotion numbers of docs/results.md ("Locomotion"), end to end, for each env: a 300k-step
# SAC run, D4RL's random / medium / medium-replay datasets from it (1M rows, seed 0), TD3+BC and
# IQL without augmentation on medium-replay (100k updates, seeds 0–2), and reverse synthesis on
# hopper-medium-replay (experiments/locomotion_reverse.sh). Steps whose output exists are skipped, so
# an interrupted run resumes. About 45 min per SAC run and 10 min per agent run on this 2-core
# machine, one at a time; the whole script is most of a working day.
#
#   bash experiments/locomotion_experiment.sh [build_dir] [out_dir]
#
# RTDIFF_LOCO_ENVS (halfcheetah hopper walker2d), RTDIFF_LOCO_SEEDS (0 1 2).
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/locomotion}"
ENVS="${RTDIFF_LOCO_ENVS:-halfcheetah hopper walker2d}"
SEEDS="${RTDIFF_LOCO_SEEDS:-0 1 2}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
export OPENBLAS_NUM_THREADS=1
mkdir -p "$OUT"

for env in $ENVS; do
  [ -f "$OUT/sac-$env/report.json" ] || "$RTDIFF" agent online --algo sac --env "$env" \
    --steps 300000 --eval-every 10000 --eval-episodes 10 --seed 0 --out "$OUT/sac-$env" --plot
  for level in random medium medium-replay; do
    policy=()
    [ "$level" = random ] || policy=(--policy-checkpoint "$OUT/sac-$env")
    [ -f "$OUT/$env-$level.hdf5" ] || "$RTDIFF" dataset generate --env "$env" --level "$level" \
      "${policy[@]}" --steps 1000000 --seed 0 --out "$OUT/$env-$level.hdf5" | tail -n 1
  done
  for seed in $SEEDS; do
    for algo in td3bc iql; do
      run="$OUT/offline/$env-mr-$algo-s$seed"
      [ -f "$run/report.json" ] || "$RTDIFF" agent train --algo "$algo" \
        --data "$OUT/$env-medium-replay.hdf5" --steps 100000 --eval-every 10000 \
        --eval-episodes 10 --seed "$seed" --out "$run" | tail -n 1
    done
  done
done

case " $ENVS " in
  *" hopper "*)
    bash "$(dirname "$0")/locomotion_reverse.sh" "$BUILD_DIR" "$OUT/hopper-medium-replay.hdf5" \
      "$OUT/reverse-hopper-mr" 10000 256 3
    # The bigger model (~35 min of training on one thread): masked short episodes only.
    RTDIFF_REVERSE_MODES=mask bash "$(dirname "$0")/locomotion_reverse.sh" "$BUILD_DIR" \
      "$OUT/hopper-medium-replay.hdf5" "$OUT/reverse-hopper-mr-w512" 30000 512 4 ;;
esac

# The table: final and best normalized score per env and algorithm, mean ± std over seeds.
/usr/bin/python3 - "$OUT" $ENVS <<'PY'
import json, os, statistics, sys
out, envs = sys.argv[1], sys.argv[2:]
print("| dataset | algorithm | seeds | final (mean ± std) | best (mean ± std) |")
print("| --- | --- | ---: | ---: | ---: |")
for env in envs:
    for algo in ("td3bc", "iql"):
        finals, bests = [], []
        for name in sorted(os.listdir(os.path.join(out, "offline"))):
            if name.startswith("%s-mr-%s-s" % (env, algo)):
                path = os.path.join(out, "offline", name, "report.json")
                if os.path.exists(path):
                    j = json.load(open(path))
                    finals.append(j["final_score"])
                    bests.append(j["best_score"])
        if not finals:
            continue
        sd = lambda v: statistics.stdev(v) if len(v) > 1 else 0.0
        print("| %s-medium-replay | %s | %d | %.1f ± %.1f | %.1f ± %.1f |" % (
            env, algo, len(finals), statistics.mean(finals), sd(finals),
            statistics.mean(bests), sd(bests)))
PY
