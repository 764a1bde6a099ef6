// OfflineAgent: an offline RL algorithm that learns from batches of transitions — TD3+BC
// (Fujimoto & Gu 2021) or IQL (Kostrikov et al. 2022), both with CORL's settings — and acts with
// its deterministic policy.
//
// Observations reaching an agent are already normalised by the caller ((s − mean)/(std + 1e-3),
// see StateNormalizer in replay_buffer.h); actions are in the env's units, within ±max_action.
// Rewards and done flags are used as given (CORL leaves Maze2D rewards unmodified).
//
// The header is torch-free; the implementations (td3_bc_agent.cc, iql_agent.cc) run on LibTorch
// CPU. Networks are initialised from `seed` through the agent's own generator, so two agents with
// the same seed and the same batches compute the same updates.
//
// Thread-safety: an agent is mutable; one thread updates it. Several agents may train at once on
// different threads (LibTorch kernels run on the calling thread when ConfigureComputeThreads(1)).
#ifndef RTDIFF_CLIENT_RL_OFFLINE_AGENT_H_
#define RTDIFF_CLIENT_RL_OFFLINE_AGENT_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/data/dataset.h"

namespace rtdiff {

enum class AgentAlgo { kTd3Bc, kIql };

// "td3bc" | "iql"; anything else is INVALID_ARGUMENT naming the valid values.
[[nodiscard]] absl::StatusOr<AgentAlgo> ParseAgentAlgo(const std::string& name);
std::string AgentAlgoName(AgentAlgo algo);

struct AgentOptions {
  AgentAlgo algo = AgentAlgo::kTd3Bc;
  int64_t obs_dim = 0;
  int64_t action_dim = 0;
  int64_t hidden = 256;  // both hidden layers of every network
  double max_action = 1.0;
  double gamma = 0.99;
  double tau = 0.005;  // target-network Polyak rate
  double actor_lr = 3e-4;
  double critic_lr = 3e-4;  // Q (and IQL's V)
  // TD3+BC
  double alpha = 2.5;
  double policy_noise = 0.2;  // × max_action
  double noise_clip = 0.5;    // × max_action
  int policy_freq = 2;
  // IQL
  double expectile = 0.7;
  double beta = 3.0;
  double max_weight = 100.0;  // exp(β·A) is clipped here
  // IQL's actor learning rate decays with a cosine from actor_lr to 0 over this many updates.
  int64_t total_updates = 1000000;
  uint64_t seed = 0;
};

// INVALID_ARGUMENT naming the field when a dimension, rate or count is out of range.
[[nodiscard]] absl::Status ValidateAgentOptions(const AgentOptions& options);

// One batch, row-major, `size` rows.
struct TransitionSample {
  int64_t size = 0;
  FloatMatrix observations;  // normalised
  FloatMatrix actions;
  std::vector<float> rewards;
  FloatMatrix next_observations;  // normalised
  std::vector<float> dones;       // 1 = terminal (no bootstrap)

  void Resize(int64_t rows, int64_t obs_dim, int64_t action_dim);
};

// What one update measured (losses of the networks updated in it; 0 where not updated).
struct UpdateStats {
  double critic_loss = 0;
  double actor_loss = 0;
  double value_loss = 0;  // IQL only
  double mean_q = 0;      // mean Q(s, a) over the batch
  bool actor_updated = false;
};

class OfflineAgent {
 public:
  virtual ~OfflineAgent() = default;
  // One gradient update on `batch`. Batches must match the agent's dimensions.
  virtual UpdateStats Update(const TransitionSample& batch) = 0;
  // The deterministic policy: `action_dim` values into `action` for one normalised observation.
  virtual void Act(const float* observation, float* action) const = 0;
  virtual int64_t updates() const = 0;
  virtual const AgentOptions& options() const = 0;
};

[[nodiscard]] absl::StatusOr<std::unique_ptr<OfflineAgent>> CreateOfflineAgent(
    const AgentOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_RL_OFFLINE_AGENT_H_
