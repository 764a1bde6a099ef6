#include "client/cli/env_commands.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/cli/cli_support.h"
#include "common/base/status_macros.h"
#include "common/env/env_registry.h"
#include "common/env/maze2d_env.h"
#include "common/env/policy_evaluation.h"

namespace rtdiff::cli {
namespace {

struct RolloutFlags {
  std::string env;
  std::string policy = "controller";
  int episodes = 100;
  uint64_t seed = 0;
  bool json = false;
};

// --policy stdio: the policy is another process (e.g. a Python trainer, examples/python). Before
// every step the observation goes to stdout as one line "obs x y vx vy" (%.17g, exact); the
// action comes back on stdin as one line "a0 a1". The first malformed line or EOF ends the
// exchange: the remaining steps act with zeros and the rollout fails naming what it read.
class StdioPolicy : public Policy {
 public:
  Action Act(const Observation& obs, const Maze2dEnv& /*env*/) override {
    if (!error_.empty()) return Action{0, 0};
    std::printf("obs %.17g %.17g %.17g %.17g\n", obs[0], obs[1], obs[2], obs[3]);
    std::fflush(stdout);
    char line[256];
    if (std::fgets(line, sizeof(line), stdin) == nullptr) {
      error_ = "stdin ended before the rollout did (expected one action line per obs line)";
      return Action{0, 0};
    }
    Action a{};
    char rest = 0;
    if (std::sscanf(line, "%lf %lf %c", &a[0], &a[1], &rest) != 2 || !std::isfinite(a[0]) ||
        !std::isfinite(a[1])) {
      error_ = absl::StrCat("stdin: expected an action line \"a0 a1\" (two finite numbers), got \"",
                            absl::StripTrailingAsciiWhitespace(line), "\"");
      return Action{0, 0};
    }
    return a;
  }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

absl::Status RunRollout(const RolloutFlags& flags) {
  absl::StatusOr<EnvSpec> spec = FindEnvSpec(flags.env);
  if (!spec.ok()) {
    return AsUsageError(
        absl::InvalidArgumentError(absl::StrCat("--env: ", spec.status().message())));
  }
  if (flags.episodes <= 0) {
    return UsageError("--episodes", absl::StrCat("must be > 0, got ", flags.episodes));
  }
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<Maze2dEnv> env, Maze2dEnv::Create(*spec));
  absl::StatusOr<std::unique_ptr<Policy>> policy =
      flags.policy == "stdio"
          ? std::make_unique<StdioPolicy>()
          : MakeBuiltinPolicy(flags.policy, env->layout(), MixSeed(flags.seed, 0x9011c7));
  if (!policy.ok()) {
    return AsUsageError(
        absl::InvalidArgumentError(absl::StrCat("--policy: ", policy.status().message())));
  }
  EvaluationOptions options;
  options.episodes = flags.episodes;
  options.seed = flags.seed;
  RTDIFF_ASSIGN_OR_RETURN(EvaluationSummary summary, EvaluatePolicy(*env, **policy, options));
  if (const auto* stdio = dynamic_cast<const StdioPolicy*>(policy->get());
      stdio != nullptr && !stdio->error().empty()) {
    return absl::InvalidArgumentError(stdio->error());
  }
  std::printf(
      "%s, policy %s, %d episodes of %d steps: return %.2f ± %.2f (std; stderr %.2f), "
      "normalized score %.1f ± %.1f (stderr)\n",
      spec->name.c_str(), flags.policy.c_str(), flags.episodes, spec->max_episode_steps,
      summary.mean_return, summary.std_return, summary.stderr_return, summary.normalized_score,
      summary.normalized_stderr);
  if (flags.json) {
    const nlohmann::json out = {
        {"env", spec->name},
        {"policy", flags.policy},
        {"episodes", flags.episodes},
        {"seed", flags.seed},
        {"mean_return", summary.mean_return},
        {"std_return", summary.std_return},
        {"stderr_return", summary.stderr_return},
        {"normalized_score", summary.normalized_score},
        {"normalized_stderr", summary.normalized_stderr},
        {"ref_min_score", spec->ref_min_score},
        {"ref_max_score", spec->ref_max_score},
    };
    std::printf("%s\n", out.dump().c_str());
  }
  return absl::OkStatus();
}

}  // namespace

void RegisterEnvCommands(CLI::App& app, int* exit_code) {
  CLI::App* env = app.add_subcommand("env", "Maze2D environments");
  env->require_subcommand(1);

  auto flags = std::make_shared<RolloutFlags>();
  CLI::App* rollout = env->add_subcommand("rollout", "Score a built-in policy the way D4RL does");
  rollout->add_option("--env", flags->env, "Environment, e.g. maze2d-umaze")->required();
  rollout
      ->add_option("--policy", flags->policy,
                   "random | controller (plans each episode) | reference-controller (D4RL's "
                   "reference script: one plan kept across episodes) | stdio (an external "
                   "policy: 'obs x y vx vy' lines out, 'a0 a1' lines in)")
      ->default_val("controller");
  rollout->add_option("--episodes", flags->episodes, "Episodes")->default_val(100);
  rollout->add_option("--seed", flags->seed, "Random seed")->default_val(0);
  rollout->add_flag("--json", flags->json, "Print one JSON object on the last line");
  rollout->callback([flags, exit_code] { *exit_code = ReportAndExitCode(RunRollout(*flags)); });

  CLI::App* list = env->add_subcommand("list", "List environment names");
  list->callback([exit_code] {
    for (const std::string& name : EnvNames()) std::printf("%s\n", name.c_str());
    *exit_code = kExitOk;
  });
}

}  // namespace rtdiff::cli
