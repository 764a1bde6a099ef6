// GenerateMaze2dDataset: D4RL's Maze2D dataset procedure (generate_maze2d_datasets.py).
//
// One continuous run with no resets: the waypoint controller drives the ball to a random goal
// (a free-or-goal cell + U(−0.1, 0.1)); when it arrives (or the episode limit passes) that row is
// marked in `timeouts` and a new goal is drawn. Optional N(0, action_noise²) noise is added before
// the clip. Rewards are then relabelled, as D4RL's relabel_maze2d_rewards.py does, for the
// EVALUATION goal (the layout's G cell, the env's default target), not for each row's own goal:
// sparse 1 if ‖obs_xy − G‖ ≤ 0.5, dense exp(−dist), so rewards[t] scores observations[t] (as
// stored, float32) for the task the agent is evaluated on — exactly EnvReward (env_reward.h). Keys:
// observations, actions, rewards, terminals (all 0), timeouts, infos/goal (the row's controller
// goal), infos/qpos, infos/qvel.
//
// One deliberate difference from D4RL's script: after a done row D4RL keeps the stale observation
// for the next row while the simulator has moved on (so its next row's observation disagrees with
// infos/qpos); here the next row starts from the simulator's real state, so every consecutive pair
// of rows is a true MuJoCo transition.
//
// Thread-safety: a pure function of its arguments.
#ifndef RTDIFF_COMMON_ENV_MAZE2D_DATASET_GENERATOR_H_
#define RTDIFF_COMMON_ENV_MAZE2D_DATASET_GENERATOR_H_

#include <cstdint>
#include <functional>

#include "absl/status/statusor.h"
#include "common/data/dataset.h"
#include "common/env/env_registry.h"

namespace rtdiff {

struct Maze2dGeneratorOptions {
  int64_t steps = 1000000;    // rows to generate; must be > 0
  uint64_t seed = 0;          // drives the start, goals, waypoint jitter and noise
  double action_noise = 0.0;  // std of Gaussian action noise; must be ≥ 0 (D4RL noisy: 0.5)
  // Called every `progress_every` rows with (rows done, rows total); may be empty.
  std::function<void(int64_t, int64_t)> progress;
  int64_t progress_every = 10000;
};

// Fails with INVALID_ARGUMENT naming the option (`steps`, `action_noise`) when it is out of range.
[[nodiscard]] absl::StatusOr<Dataset> GenerateMaze2dDataset(const EnvSpec& spec,
                                                            const Maze2dGeneratorOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_MAZE2D_DATASET_GENERATOR_H_
