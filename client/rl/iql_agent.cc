// IQL (Kostrikov et al. 2022) as CORL implements it: V by expectile regression on min of the
// target twin Q, Q by TD on V(s'), and advantage-weighted regression of a Gaussian policy (tanh
// mean, state-independent log-std clamped to [−20, 2]) with a cosine-decayed learning rate.
#include <ATen/CPUGeneratorImpl.h>

#include <cmath>

#include "client/rl/agent_losses.h"
#include "client/rl/agent_networks.h"
#include "client/rl/offline_agent_impls.h"

namespace rtdiff::agent {
namespace {

constexpr double kLogStdMin = -20.0;
constexpr double kLogStdMax = 2.0;

class IqlAgent final : public OfflineAgent {
 public:
  explicit IqlAgent(const AgentOptions& o)
      : options_(o),
        gen_(at::detail::createCPUGenerator(o.seed)),
        actor_({o.obs_dim, o.hidden, o.hidden, o.action_dim}, gen_),
        log_std_(torch::zeros({o.action_dim}, torch::kFloat32).requires_grad_(true)),
        critic_(2, {o.obs_dim + o.action_dim, o.hidden, o.hidden, 1}, gen_),
        value_({o.obs_dim, o.hidden, o.hidden, 1}, gen_),
        critic_target_(critic_.Clone()),
        actor_opt_(ActorParameters(), torch::optim::AdamOptions(o.actor_lr)),
        critic_opt_(critic_.parameters(), torch::optim::AdamOptions(o.critic_lr)),
        value_opt_(value_.parameters(), torch::optim::AdamOptions(o.critic_lr)) {}

  UpdateStats Update(const TransitionSample& b) override {
    const int64_t n = b.size;
    const torch::Tensor s = ViewMatrix(b.observations.data.data(), n, options_.obs_dim);
    const torch::Tensor a = ViewMatrix(b.actions.data.data(), n, options_.action_dim);
    const torch::Tensor r = ViewMatrix(b.rewards.data(), n, 1);
    const torch::Tensor s2 = ViewMatrix(b.next_observations.data.data(), n, options_.obs_dim);
    const torch::Tensor d = ViewMatrix(b.dones.data(), n, 1);
    const torch::Tensor sa = torch::cat({s, a}, 1);

    torch::Tensor target_q, next_v;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor tq = critic_target_.Forward(sa);
      target_q = torch::min(tq[0], tq[1]);
      next_v = value_.Forward(s2);
    }
    // V: expectile regression towards min target Q.
    const torch::Tensor v = value_.Forward(s);
    const torch::Tensor advantage = target_q - v;
    const torch::Tensor value_loss = ExpectileLoss(advantage, options_.expectile);
    value_opt_.zero_grad();
    value_loss.backward();
    value_opt_.step();

    // Q: TD towards r + γ(1 − d)V(s').
    const torch::Tensor td_target = r + (1.0 - d) * options_.gamma * next_v;
    const torch::Tensor q = critic_.Forward(sa);
    const torch::Tensor critic_loss =
        0.5 * (torch::mse_loss(q[0], td_target) + torch::mse_loss(q[1], td_target));
    critic_opt_.zero_grad();
    critic_loss.backward();
    critic_opt_.step();
    SoftUpdate(critic_target_.parameters(), critic_.parameters(), options_.tau);

    // Policy: advantage-weighted log-likelihood of the data action.
    const torch::Tensor weights =
        AdvantageWeights(advantage.detach(), options_.beta, options_.max_weight).squeeze(1);
    const torch::Tensor mean = torch::tanh(actor_.Forward(s));
    const torch::Tensor log_prob = GaussianLogProb(a, mean, log_std_.clamp(kLogStdMin, kLogStdMax));
    const torch::Tensor actor_loss = -(weights * log_prob).mean();
    actor_opt_.zero_grad();
    actor_loss.backward();
    actor_opt_.step();
    ++updates_;
    SetActorLearningRate();

    UpdateStats stats;
    stats.value_loss = value_loss.item<double>();
    stats.critic_loss = critic_loss.item<double>();
    stats.actor_loss = actor_loss.item<double>();
    stats.mean_q = q[0].mean().item<double>();
    stats.actor_updated = true;
    return stats;
  }

  void Act(const float* observation, float* action) const override {
    torch::NoGradGuard no_grad;
    const torch::Tensor s = ViewMatrix(observation, 1, options_.obs_dim);
    const double max_a = options_.max_action;
    const torch::Tensor out =
        (max_a * torch::tanh(actor_.Forward(s))).clamp(-max_a, max_a).contiguous();
    std::copy_n(out.data_ptr<float>(), options_.action_dim, action);
  }

  int64_t updates() const override { return updates_; }
  const AgentOptions& options() const override { return options_; }

 private:
  std::vector<torch::Tensor> ActorParameters() const {
    std::vector<torch::Tensor> params = actor_.parameters();
    params.push_back(log_std_);
    return params;
  }

  // CosineAnnealingLR(T_max = total_updates, eta_min = 0), stepped after every actor update.
  void SetActorLearningRate() {
    const double progress =
        std::min(1.0, static_cast<double>(updates_) / static_cast<double>(options_.total_updates));
    const double lr = options_.actor_lr * 0.5 * (1.0 + std::cos(M_PI * progress));
    static_cast<torch::optim::AdamOptions&>(actor_opt_.param_groups()[0].options()).lr(lr);
  }

  AgentOptions options_;
  at::Generator gen_;
  Mlp actor_;
  torch::Tensor log_std_;
  StackedMlp critic_;
  Mlp value_;
  StackedMlp critic_target_;
  torch::optim::Adam actor_opt_;
  torch::optim::Adam critic_opt_;
  torch::optim::Adam value_opt_;
  int64_t updates_ = 0;
};

}  // namespace

std::unique_ptr<OfflineAgent> MakeIqlAgent(const AgentOptions& options) {
  return std::make_unique<IqlAgent>(options);
}

}  // namespace rtdiff::agent
