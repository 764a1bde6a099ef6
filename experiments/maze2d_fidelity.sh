#!/usr/bin/env bash
# Reproduces the Maze2D physics-fidelity numbers in docs/environments.md: for each maze, a uniform
# random policy over many episodes (D4RL's reference minimum), the controller planning each
# episode afresh, and D4RL's reference procedure (one controller kept across episodes).
#
#   bash experiments/maze2d_fidelity.sh [build_dir] [random_episodes] [controller_episodes] [seed]
set -euo pipefail
BUILD_DIR="${1:-build}"
RANDOM_EPISODES="${2:-1000}"
CONTROLLER_EPISODES="${3:-100}"
SEED="${4:-0}"
RTDIFF="$BUILD_DIR/bin/rtdiff"
printf "%-14s %-21s %8s %9s %8s %8s %9s %10s\n" env policy episodes return stderr ref ratio normalized
for env in maze2d-umaze maze2d-medium maze2d-large; do
  for policy in random controller reference-controller; do
    episodes=$CONTROLLER_EPISODES
    [ "$policy" = random ] && episodes=$RANDOM_EPISODES
    json=$("$RTDIFF" env rollout --env "$env" --policy "$policy" --episodes "$episodes" \
      --seed "$SEED" --json | tail -n 1)
    /usr/bin/python3 - "$env" "$policy" "$json" <<'PY'
import json, sys
env, policy, j = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
ref = j["ref_min_score"] if policy == "random" else j["ref_max_score"]
print("%-14s %-21s %8d %9.2f %8.2f %8.2f %9.2f %10.1f" % (
    env, policy, j["episodes"], j["mean_return"], j["stderr_return"], ref,
    j["mean_return"] / ref, j["normalized_score"]))
PY
  done
done
