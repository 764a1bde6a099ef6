// Policy evaluation on Maze2D the way D4RL scores it: episodes of exactly max_episode_steps steps
// from D4RL resets, return = sum of rewards, normalized score against the reference returns.
//
// Policies are an interface because there are real alternatives: the uniform random policy (the
// reference minimum), the waypoint controller planning each episode afresh, D4RL's reference
// procedure (one controller kept across episodes, so later episodes reuse the first episode's
// plan), and learned policies from the RL trainer.
//
// Thread-safety: a Policy is mutable; EvaluatePolicy uses one policy and one env on the calling
// thread.
#ifndef RTDIFF_COMMON_ENV_POLICY_EVALUATION_H_
#define RTDIFF_COMMON_ENV_POLICY_EVALUATION_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/env/maze2d_env.h"

namespace rtdiff {

class Policy {
 public:
  virtual ~Policy() = default;
  // Called after each reset, before the episode's first Act().
  virtual void BeginEpisode(const Maze2dEnv& env) {}
  virtual Action Act(const Observation& obs, const Maze2dEnv& env) = 0;
};

// Built-in policies by name: "random", "controller" (fresh plan per episode) and
// "reference-controller" (D4RL's reference script: the plan is made once, at the first episode).
// Unknown names give INVALID_ARGUMENT listing the valid ones. `seed` drives the policy's own
// randomness (random actions, waypoint jitter).
[[nodiscard]] absl::StatusOr<std::unique_ptr<Policy>> MakeBuiltinPolicy(const std::string& name,
                                                                        const MazeLayout& layout,
                                                                        uint64_t seed);
std::vector<std::string> BuiltinPolicyNames();

struct EvaluationOptions {
  int episodes = 100;  // must be > 0
  uint64_t seed = 0;   // episode k resets with MixSeed(seed, k)
};

struct EvaluationSummary {
  std::vector<double> returns;
  double mean_return = 0;
  double std_return = 0;        // population std over episodes
  double stderr_return = 0;     // std / sqrt(episodes)
  double normalized_score = 0;  // of the mean return
  double normalized_stderr = 0;
};

[[nodiscard]] absl::StatusOr<EvaluationSummary> EvaluatePolicy(Maze2dEnv& env, Policy& policy,
                                                               const EvaluationOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_POLICY_EVALUATION_H_
