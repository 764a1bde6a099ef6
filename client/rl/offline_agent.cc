#include "client/rl/offline_agent.h"

#include "absl/strings/str_cat.h"
#include "client/rl/offline_agent_impls.h"

namespace rtdiff {

absl::StatusOr<AgentAlgo> ParseAgentAlgo(const std::string& name) {
  if (name == "td3bc") return AgentAlgo::kTd3Bc;
  if (name == "iql") return AgentAlgo::kIql;
  return absl::InvalidArgumentError(
      absl::StrCat("algo: unknown algorithm '", name, "', expected td3bc or iql"));
}

std::string AgentAlgoName(AgentAlgo algo) { return algo == AgentAlgo::kIql ? "iql" : "td3bc"; }

absl::Status ValidateAgentOptions(const AgentOptions& o) {
  auto bad = [](const char* field, const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat("agent options: ", field, " ", what));
  };
  if (o.obs_dim < 1) return bad("obs_dim", absl::StrCat("must be >= 1, got ", o.obs_dim));
  if (o.action_dim < 1) return bad("action_dim", absl::StrCat("must be >= 1, got ", o.action_dim));
  if (o.hidden < 1) return bad("hidden", absl::StrCat("must be >= 1, got ", o.hidden));
  if (!(o.max_action > 0))
    return bad("max_action", absl::StrCat("must be > 0, got ", o.max_action));
  if (!(o.gamma >= 0 && o.gamma <= 1))
    return bad("gamma", absl::StrCat("must be in [0, 1], got ", o.gamma));
  if (!(o.tau > 0 && o.tau <= 1)) return bad("tau", absl::StrCat("must be in (0, 1], got ", o.tau));
  if (!(o.actor_lr > 0)) return bad("actor_lr", absl::StrCat("must be > 0, got ", o.actor_lr));
  if (!(o.critic_lr > 0)) return bad("critic_lr", absl::StrCat("must be > 0, got ", o.critic_lr));
  if (o.policy_freq < 1)
    return bad("policy_freq", absl::StrCat("must be >= 1, got ", o.policy_freq));
  if (!(o.expectile > 0 && o.expectile < 1)) {
    return bad("expectile", absl::StrCat("must be in (0, 1), got ", o.expectile));
  }
  if (o.total_updates < 1) {
    return bad("total_updates", absl::StrCat("must be >= 1, got ", o.total_updates));
  }
  return absl::OkStatus();
}

void TransitionSample::Resize(int64_t rows, int64_t obs_dim, int64_t action_dim) {
  size = rows;
  observations = FloatMatrix(rows, obs_dim);
  actions = FloatMatrix(rows, action_dim);
  rewards.assign(static_cast<size_t>(rows), 0.0f);
  next_observations = FloatMatrix(rows, obs_dim);
  dones.assign(static_cast<size_t>(rows), 0.0f);
}

absl::StatusOr<std::unique_ptr<OfflineAgent>> CreateOfflineAgent(const AgentOptions& options) {
  if (absl::Status s = ValidateAgentOptions(options); !s.ok()) return s;
  if (options.algo == AgentAlgo::kIql) return agent::MakeIqlAgent(options);
  return agent::MakeTd3BcAgent(options);
}

}  // namespace rtdiff
