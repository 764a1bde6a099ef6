// TD3+BC (Fujimoto & Gu 2021) as CORL implements it: twin critics with target policy smoothing,
// a delayed actor trained on −λ·Q1(s, π(s)) + (π(s) − a)², λ = α / mean|Q1|, Polyak targets.
#include <ATen/CPUGeneratorImpl.h>

#include "client/rl/agent_losses.h"
#include "client/rl/agent_networks.h"
#include "client/rl/offline_agent_impls.h"

namespace rtdiff::agent {
namespace {

class Td3BcAgent final : public OfflineAgent {
 public:
  explicit Td3BcAgent(const AgentOptions& o)
      : options_(o),
        gen_(at::detail::createCPUGenerator(o.seed)),
        actor_({o.obs_dim, o.hidden, o.hidden, o.action_dim}, gen_),
        critic_(2, {o.obs_dim + o.action_dim, o.hidden, o.hidden, 1}, gen_),
        actor_target_(actor_.Clone()),
        critic_target_(critic_.Clone()),
        actor_opt_(actor_.parameters(), torch::optim::AdamOptions(o.actor_lr)),
        critic_opt_(critic_.parameters(), torch::optim::AdamOptions(o.critic_lr)) {}

  UpdateStats Update(const TransitionSample& b) override {
    ++updates_;
    const int64_t n = b.size;
    const torch::Tensor s = ViewMatrix(b.observations.data.data(), n, options_.obs_dim);
    const torch::Tensor a = ViewMatrix(b.actions.data.data(), n, options_.action_dim);
    const torch::Tensor r = ViewMatrix(b.rewards.data(), n, 1);
    const torch::Tensor s2 = ViewMatrix(b.next_observations.data.data(), n, options_.obs_dim);
    const torch::Tensor d = ViewMatrix(b.dones.data(), n, 1);
    const double max_a = options_.max_action;

    torch::Tensor target;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor noise =
          (torch::randn({n, options_.action_dim}, gen_, torch::kFloat32) *
           (options_.policy_noise * max_a))
              .clamp_(-options_.noise_clip * max_a, options_.noise_clip * max_a);
      const torch::Tensor next_a =
          (max_a * torch::tanh(actor_target_.Forward(s2)) + noise).clamp_(-max_a, max_a);
      const torch::Tensor tq = critic_target_.Forward(torch::cat({s2, next_a}, 1));
      target = r + (1.0 - d) * options_.gamma * torch::min(tq[0], tq[1]);
    }
    const torch::Tensor q = critic_.Forward(torch::cat({s, a}, 1));
    const torch::Tensor critic_loss = torch::mse_loss(q[0], target) + torch::mse_loss(q[1], target);
    critic_opt_.zero_grad();
    critic_loss.backward();
    critic_opt_.step();

    UpdateStats stats;
    stats.critic_loss = critic_loss.item<double>();
    stats.mean_q = q[0].mean().item<double>();
    if (updates_ % options_.policy_freq == 0) {
      FrozenParameters frozen(critic_.parameters());
      const torch::Tensor pi = max_a * torch::tanh(actor_.Forward(s));
      const torch::Tensor q1 = critic_.ForwardMember(0, torch::cat({s, pi}, 1));
      const torch::Tensor actor_loss = Td3BcActorLoss(q1, pi, a, options_.alpha);
      actor_opt_.zero_grad();
      actor_loss.backward();
      actor_opt_.step();
      stats.actor_loss = actor_loss.item<double>();
      stats.actor_updated = true;
      SoftUpdate(critic_target_.parameters(), critic_.parameters(), options_.tau);
      SoftUpdate(actor_target_.parameters(), actor_.parameters(), options_.tau);
    }
    return stats;
  }

  void Act(const float* observation, float* action) const override {
    torch::NoGradGuard no_grad;
    const torch::Tensor s = ViewMatrix(observation, 1, options_.obs_dim);
    const torch::Tensor out = (options_.max_action * torch::tanh(actor_.Forward(s))).contiguous();
    std::copy_n(out.data_ptr<float>(), options_.action_dim, action);
  }

  int64_t updates() const override { return updates_; }
  const AgentOptions& options() const override { return options_; }

 private:
  AgentOptions options_;
  at::Generator gen_;
  Mlp actor_;
  StackedMlp critic_;
  Mlp actor_target_;
  StackedMlp critic_target_;
  torch::optim::Adam actor_opt_;
  torch::optim::Adam critic_opt_;
  int64_t updates_ = 0;
};

}  // namespace

std::unique_ptr<OfflineAgent> MakeTd3BcAgent(const AgentOptions& options) {
  return std::make_unique<Td3BcAgent>(options);
}

}  // namespace rtdiff::agent
