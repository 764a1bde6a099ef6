// EnvReward: the known reward function of a registered environment (env_registry.h), for
// labelling synthetic transitions with the reward the real task gives instead of the model's
// guess (`rtdiff synthesize --rewards env`).
//
// Convention: a transition (s, a, s') is rewarded for s, as the dataset's rows are —
// D4RL's relabel_maze2d_rewards.py sets rewards[t] from observations[t], and rtdiff's generator
// does the same (maze2d_dataset_generator.h) — not for s' as Maze2dEnv::Step() rewards the state
// it arrives in. Real and synthetic rows of one replay buffer therefore agree.
//
// Maze2D: the evaluation goal is the layout's G cell (qpos = (row, col)); sparse rewards are 1 when
// ‖s_xy − goal‖ ≤ 0.5 else 0, dense rewards exp(−‖s_xy − goal‖).
//
// Thread-safety: immutable after ForEnv; operator() may run concurrently. No MuJoCo needed.
#ifndef RTDIFF_COMMON_ENV_ENV_REWARD_H_
#define RTDIFF_COMMON_ENV_ENV_REWARD_H_

#include <array>
#include <string>

#include "absl/status/statusor.h"
#include "common/env/env_registry.h"

namespace rtdiff {

// Maze2D's reward for a ball at (x, y) with target (tx, ty): the radius of the sparse reward.
inline constexpr double kMaze2dSparseRadius = 0.5;
double Maze2dReward(RewardType type, double x, double y, const std::array<double, 2>& target);

class EnvReward {
 public:
  // NOT_FOUND listing the known names when `env_name` is not registered (an empty name included:
  // "the model does not say which environment it was trained on").
  [[nodiscard]] static absl::StatusOr<EnvReward> ForEnv(const std::string& env_name);

  // The reward of a transition that starts in observation `obs` ([x, y, vx, vy]).
  double operator()(const float* obs) const;

  const EnvSpec& spec() const { return spec_; }
  const std::array<double, 2>& goal() const { return goal_; }

 private:
  EnvReward(EnvSpec spec, std::array<double, 2> goal) : spec_(std::move(spec)), goal_(goal) {}
  EnvSpec spec_;
  std::array<double, 2> goal_;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_ENV_REWARD_H_
