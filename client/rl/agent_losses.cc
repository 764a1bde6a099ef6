#include "client/rl/agent_losses.h"

#include <cmath>

namespace rtdiff::agent {

torch::Tensor ExpectileLoss(const torch::Tensor& diff, double tau) {
  const torch::Tensor weight = torch::abs(tau - (diff < 0).to(torch::kFloat32));
  return (weight * diff * diff).mean();
}

torch::Tensor Td3BcActorLoss(const torch::Tensor& q, const torch::Tensor& pi,
                             const torch::Tensor& data_action, double alpha) {
  const torch::Tensor lambda = alpha / q.abs().mean().detach();
  return -lambda * q.mean() + torch::mse_loss(pi, data_action);
}

torch::Tensor AdvantageWeights(const torch::Tensor& advantage, double beta, double max_weight) {
  torch::NoGradGuard no_grad;
  return torch::exp(beta * advantage).clamp_max(max_weight);
}

torch::Tensor GaussianLogProb(const torch::Tensor& x, const torch::Tensor& mean,
                              const torch::Tensor& log_std) {
  static const double kHalfLogTwoPi = 0.5 * std::log(2.0 * M_PI);
  const torch::Tensor z = (x - mean) * torch::exp(-log_std);
  return (-0.5 * z * z - log_std - kHalfLogTwoPi).sum(-1);
}

}  // namespace rtdiff::agent
