#include "common/env/maze2d_dataset_generator.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/env/maze2d_env.h"
#include "common/env/waypoint_controller.h"

namespace rtdiff {
namespace {

std::array<double, 2> DrawGoal(const MazeLayout& layout, Rng& rng) {
  const auto& cells = layout.FreeAndGoalCells();
  const GridCell cell = cells[rng.UniformInt(cells.size())];
  return {cell.row + rng.Uniform(-0.1, 0.1), cell.col + rng.Uniform(-0.1, 0.1)};
}

}  // namespace

absl::StatusOr<Dataset> GenerateMaze2dDataset(const EnvSpec& spec,
                                              const Maze2dGeneratorOptions& options) {
  if (options.steps <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("steps must be > 0, got ", options.steps));
  }
  if (!(options.action_noise >= 0.0) || !std::isfinite(options.action_noise)) {
    return absl::InvalidArgumentError(
        absl::StrCat("action_noise must be a finite value >= 0, got ", options.action_noise));
  }
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<Maze2dEnv> env, Maze2dEnv::Create(spec));
  // Independent streams for the environment, the controller's jitter and the action noise.
  Rng env_rng(MixSeed(options.seed, 0));
  Rng noise_rng(MixSeed(options.seed, 1));
  WaypointController controller(env->layout(), MixSeed(options.seed, 2));

  const int64_t n = options.steps;
  Dataset d;
  d.env_name = spec.name;
  d.observations = FloatMatrix(n, 4);
  d.actions = FloatMatrix(n, 2);
  d.rewards.assign(static_cast<size_t>(n), 0.0f);
  d.terminals.assign(static_cast<size_t>(n), 0);
  d.timeouts.assign(static_cast<size_t>(n), 0);
  d.goals = FloatMatrix(n, 2);
  d.qpos = FloatMatrix(n, 2);
  d.qvel = FloatMatrix(n, 2);

  const std::array<double, 2> evaluation_goal = env->target();  // the G cell
  std::array<double, 2> goal = DrawGoal(env->layout(), env_rng);
  env->SetTarget(goal[0], goal[1]);
  Observation s = env->Reset(env_rng);
  int episode_step = 0;
  for (int64_t t = 0; t < n; ++t) {
    WaypointController::Decision decision =
        controller.Act({s[0], s[1]}, {s[2], s[3]}, env->target());
    Action action = decision.action;
    if (options.action_noise > 0.0) {
      for (double& a : action) a += noise_rng.Normal() * options.action_noise;
    }
    for (double& a : action) a = std::clamp(a, -1.0, 1.0);
    const bool done = decision.solved || episode_step >= spec.max_episode_steps;

    for (int i = 0; i < 4; ++i) d.observations.at(t, i) = static_cast<float>(s[i]);
    for (int i = 0; i < 2; ++i) {
      d.actions.at(t, i) = static_cast<float>(action[i]);
      d.goals.at(t, i) = static_cast<float>(env->target()[i]);
      d.qpos.at(t, i) = static_cast<float>(s[i]);
      d.qvel.at(t, i) = static_cast<float>(s[2 + i]);
    }
    // From the observation as stored (float32), as relabel_maze2d_rewards.py reads it, so the
    // reward of a row is a function of that row alone (EnvReward gives the same).
    d.rewards[t] = static_cast<float>(
        env->RewardAt(d.observations.at(t, 0), d.observations.at(t, 1), evaluation_goal));
    d.timeouts[t] = done ? 1 : 0;

    s = env->Step(action).obs;
    ++episode_step;
    if (done) {
      goal = DrawGoal(env->layout(), env_rng);
      env->SetTarget(goal[0], goal[1]);
      episode_step = 0;
    }
    if (options.progress && ((t + 1) % options.progress_every == 0 || t + 1 == n)) {
      options.progress(t + 1, n);
    }
  }
  return d;
}

}  // namespace rtdiff
