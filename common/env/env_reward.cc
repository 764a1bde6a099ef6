#include "common/env/env_reward.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/env/maze_layout.h"

namespace rtdiff {

double Maze2dReward(RewardType type, double x, double y, const std::array<double, 2>& target) {
  const double dist = std::hypot(x - target[0], y - target[1]);
  if (type == RewardType::kDense) return std::exp(-dist);
  return dist <= kMaze2dSparseRadius ? 1.0 : 0.0;
}

absl::StatusOr<EnvReward> EnvReward::ForEnv(const std::string& env_name) {
  if (env_name.empty()) {
    return absl::NotFoundError(
        "the environment is unknown (the model does not say which environment it was trained "
        "on), so its reward function is too");
  }
  absl::StatusOr<EnvSpec> spec = FindEnvSpec(env_name);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<MazeLayout> layout = MazeLayout::Parse(spec->layout);
  if (!layout.ok()) return layout.status();
  if (!layout->has_goal()) {
    return absl::FailedPreconditionError(
        absl::StrCat(env_name, ": the layout has no goal cell, so no evaluation goal"));
  }
  const GridCell goal = layout->goal();
  return EnvReward(*std::move(spec),
                   {static_cast<double>(goal.row), static_cast<double>(goal.col)});
}

double EnvReward::operator()(const float* obs) const {
  return Maze2dReward(spec_.reward_type, obs[0], obs[1], goal_);
}

}  // namespace rtdiff
