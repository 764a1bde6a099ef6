#!/usr/bin/env bash
# A quick check of the locomotion path end to end (docs/environments.md): for each of
# halfcheetah, hopper and walker2d, a small random dataset and a short SAC run, a dataset rolled
# out from that run's last policy, a tiny reverse model trained on it, synthesis from it and the
# analysis against MuJoCo. About 10 minutes on this 2-core machine; a smoke test, not a result
# (the SAC runs are far too short to reach any D4RL level).
#
#   bash experiments/locomotion_smoke.sh [build_dir] [out_dir]
#
# RTDIFF_SMOKE_ENVS (halfcheetah hopper walker2d), RTDIFF_SMOKE_ROWS (20000),
# RTDIFF_SMOKE_SAC_STEPS (20000).
set -euo pipefail
BUILD_DIR="${1:-build}"
OUT="${2:-out/locomotion_smoke}"
ENVS="${RTDIFF_SMOKE_ENVS:-halfcheetah hopper walker2d}"
ROWS="${RTDIFF_SMOKE_ROWS:-20000}"
SAC_STEPS="${RTDIFF_SMOKE_SAC_STEPS:-20000}"
RTDIFF="$(cd "$BUILD_DIR" && pwd)/bin/rtdiff"
mkdir -p "$OUT"
start=$SECONDS
for env in $ENVS; do
  echo "== $env"
  "$RTDIFF" dataset generate --env "$env" --level random --steps "$ROWS" --seed 0 \
    --out "$OUT/$env-random.hdf5" | tail -n 1
  "$RTDIFF" agent online --algo sac --env "$env" --steps "$SAC_STEPS" --warmup-steps 5000 \
    --eval-every "$SAC_STEPS" --eval-episodes 3 --seed 0 --out "$OUT/$env-sac" | tail -n 1
  "$RTDIFF" dataset generate --env "$env" --level expert --steps "$ROWS" --seed 1 \
    --policy-checkpoint "$OUT/$env-sac" --out "$OUT/$env-sac.hdf5" | tail -n 1
  "$RTDIFF" train --data "$OUT/$env-sac.hdf5" --out "$OUT/repo/$env/1" --direction reverse \
    --horizon 8 --width 128 --depth 2 --steps 2000 --ood-clusters 8 --seed 0 --threads 1 \
    --overwrite | tail -n 1
  "$RTDIFF" synthesize --model "$OUT/repo/$env/1" --num-transitions 5000 --seed 0 --steps 16 \
    --threads 1 --out "$OUT/$env-synthetic.hdf5" | tail -n 1
  "$RTDIFF" analyze --model "$OUT/repo/$env/1" --data "$OUT/$env-sac.hdf5" \
    --synthetic "$OUT/$env-synthetic.hdf5" | grep -E "model error|step length|transition types"
done
echo "locomotion smoke: $(( SECONDS - start )) s for $ENVS; outputs in $OUT"
