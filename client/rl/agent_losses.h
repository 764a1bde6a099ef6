// The loss terms of TD3+BC and IQL as functions of tensors (internal to client/, includes torch),
// so the agents and their tests share one definition.
#ifndef RTDIFF_CLIENT_RL_AGENT_LOSSES_H_
#define RTDIFF_CLIENT_RL_AGENT_LOSSES_H_

#include <torch/torch.h>

namespace rtdiff::agent {

// IQL's asymmetric L2: mean over elements of |tau − 1(diff < 0)| · diff², diff = Q − V.
torch::Tensor ExpectileLoss(const torch::Tensor& diff, double tau);

// TD3+BC's actor loss: −λ·mean(q) + mean((pi − data_action)²) with λ = alpha / mean|q|, λ held
// constant (detached). `q` = Q1(s, π(s)), [B, 1]; pi and data_action [B, action_dim].
torch::Tensor Td3BcActorLoss(const torch::Tensor& q, const torch::Tensor& pi,
                             const torch::Tensor& data_action, double alpha);

// IQL's advantage weights exp(beta·advantage) clipped at max_weight (no gradient).
torch::Tensor AdvantageWeights(const torch::Tensor& advantage, double beta, double max_weight);

// Log-density of `x` under a diagonal Gaussian (mean [B, d], log_std [d]), summed over d → [B].
torch::Tensor GaussianLogProb(const torch::Tensor& x, const torch::Tensor& mean,
                              const torch::Tensor& log_std);

}  // namespace rtdiff::agent

#endif  // RTDIFF_CLIENT_RL_AGENT_LOSSES_H_
