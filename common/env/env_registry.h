// The Maze2D environments rtdiff knows, by name, with D4RL's settings and reference returns.
//
// Names: maze2d-umaze, maze2d-medium, maze2d-large (sparse reward) and the same with -dense.
// A trailing "-v1" (D4RL's version suffix) is accepted and ignored.
//
// Thread-safety: the registry is immutable static data.
#ifndef RTDIFF_COMMON_ENV_ENV_REGISTRY_H_
#define RTDIFF_COMMON_ENV_ENV_REGISTRY_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

enum class RewardType { kSparse, kDense };

struct EnvSpec {
  std::string name;    // canonical name, e.g. "maze2d-umaze"
  std::string layout;  // D4RL layout string
  RewardType reward_type = RewardType::kSparse;
  int max_episode_steps = 0;          // gym TimeLimit: 300 / 600 / 800
  double ref_min_score = 0;           // D4RL random-policy return (100 episodes)
  double ref_max_score = 0;           // D4RL reference-controller return (100 episodes)
  int64_t default_dataset_steps = 0;  // D4RL dataset size: 1M / 2M / 4M
};

// Looks up an environment. Unknown names give NOT_FOUND listing every valid name.
[[nodiscard]] absl::StatusOr<EnvSpec> FindEnvSpec(const std::string& name);

// Every canonical name, in a stable order.
std::vector<std::string> EnvNames();

// D4RL normalized score: 100 · (return − ref_min) / (ref_max − ref_min).
double NormalizedScore(const EnvSpec& spec, double episode_return);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_ENV_REGISTRY_H_
