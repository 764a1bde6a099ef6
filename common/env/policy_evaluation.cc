#include "common/env/policy_evaluation.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/env/waypoint_controller.h"

namespace rtdiff {
namespace {

class RandomPolicy final : public Policy {
 public:
  explicit RandomPolicy(uint64_t seed) : rng_(seed) {}
  Action Act(const Observation&, const Maze2dEnv&) override {
    return {rng_.Uniform(-1.0, 1.0), rng_.Uniform(-1.0, 1.0)};
  }

 private:
  Rng rng_;
};

class ControllerPolicy final : public Policy {
 public:
  ControllerPolicy(const MazeLayout& layout, uint64_t seed, bool replan_each_episode)
      : controller_(layout, seed), replan_each_episode_(replan_each_episode) {}
  void BeginEpisode(const Maze2dEnv&) override {
    if (replan_each_episode_) controller_.Replan();
  }
  Action Act(const Observation& obs, const Maze2dEnv& env) override {
    return controller_.Act({obs[0], obs[1]}, {obs[2], obs[3]}, env.target()).action;
  }

 private:
  WaypointController controller_;
  bool replan_each_episode_;
};

}  // namespace

std::vector<std::string> BuiltinPolicyNames() {
  return {"random", "controller", "reference-controller"};
}

absl::StatusOr<std::unique_ptr<Policy>> MakeBuiltinPolicy(const std::string& name,
                                                          const MazeLayout& layout, uint64_t seed) {
  if (name == "random") return std::make_unique<RandomPolicy>(seed);
  if (name == "controller") return std::make_unique<ControllerPolicy>(layout, seed, true);
  if (name == "reference-controller") {
    return std::make_unique<ControllerPolicy>(layout, seed, false);
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unknown policy '", name, "'; valid policies: ", absl::StrJoin(BuiltinPolicyNames(), ", ")));
}

absl::StatusOr<EvaluationSummary> EvaluatePolicy(Maze2dEnv& env, Policy& policy,
                                                 const EvaluationOptions& options) {
  if (options.episodes <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("episodes must be > 0, got ", options.episodes));
  }
  EvaluationSummary summary;
  for (int k = 0; k < options.episodes; ++k) {
    Observation obs = env.Reset(MixSeed(options.seed, static_cast<uint64_t>(k)));
    policy.BeginEpisode(env);
    double episode_return = 0.0;
    for (int t = 0; t < env.spec().max_episode_steps; ++t) {
      const StepResult step = env.Step(policy.Act(obs, env));
      episode_return += step.reward;
      obs = step.obs;
    }
    summary.returns.push_back(episode_return);
  }
  const double n = static_cast<double>(summary.returns.size());
  for (double r : summary.returns) summary.mean_return += r / n;
  for (double r : summary.returns) {
    summary.std_return += (r - summary.mean_return) * (r - summary.mean_return) / n;
  }
  summary.std_return = std::sqrt(summary.std_return);
  summary.stderr_return = summary.std_return / std::sqrt(n);
  summary.normalized_score = NormalizedScore(env.spec(), summary.mean_return);
  summary.normalized_stderr =
      100.0 * summary.stderr_return / (env.spec().ref_max_score - env.spec().ref_min_score);
  return summary;
}

}  // namespace rtdiff
