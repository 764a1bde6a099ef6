// The small LibTorch networks of the offline agents (internal to client/, includes torch).
//
// Networks are plain tensors with a functional forward (addmm/baddbmm + ReLU) rather than
// torch::nn modules: an update runs a few hundred tiny ops, and the per-op overhead is what the
// agent benchmark measures. Layers are initialised like torch.nn.Linear (weights and biases
// U(−1/√fan_in, 1/√fan_in)) from the generator passed in.
//
// Thread-safety: a network is mutable state owned by one agent.
#ifndef RTDIFF_CLIENT_RL_AGENT_NETWORKS_H_
#define RTDIFF_CLIENT_RL_AGENT_NETWORKS_H_

#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace rtdiff::agent {

// A ReLU MLP: sizes {in, h1, …, out}; no activation after the last layer.
class Mlp {
 public:
  Mlp(const std::vector<int64_t>& sizes, at::Generator& gen);
  torch::Tensor Forward(const torch::Tensor& x) const;
  std::vector<torch::Tensor> parameters() const;
  // A detached copy with requires_grad off (for target networks).
  Mlp Clone() const;

 private:
  Mlp() = default;
  std::vector<torch::Tensor> weights_;  // [in, out]
  std::vector<torch::Tensor> biases_;   // [out]
};

// `count` MLPs of the same shape evaluated together with batched products (the twin critics):
// Forward([B, in]) → [count, B, out]; ForwardMember(k, x) → [B, out] runs member k alone.
class StackedMlp {
 public:
  StackedMlp(int64_t count, const std::vector<int64_t>& sizes, at::Generator& gen);
  torch::Tensor Forward(const torch::Tensor& x) const;
  torch::Tensor ForwardMember(int64_t k, const torch::Tensor& x) const;
  std::vector<torch::Tensor> parameters() const;
  StackedMlp Clone() const;

 private:
  StackedMlp() = default;
  std::vector<torch::Tensor> weights_;  // [count, in, out]
  std::vector<torch::Tensor> biases_;   // [count, 1, out]
};

// target ← (1 − tau)·target + tau·source, parameter by parameter (same order and shapes).
void SoftUpdate(const std::vector<torch::Tensor>& target, const std::vector<torch::Tensor>& source,
                double tau);

// Turns requires_grad off for `params` for its lifetime (so a backward pass through a network
// does not compute gradients for its weights), and back on afterwards.
class FrozenParameters {
 public:
  explicit FrozenParameters(std::vector<torch::Tensor> params);
  ~FrozenParameters();
  FrozenParameters(const FrozenParameters&) = delete;
  FrozenParameters& operator=(const FrozenParameters&) = delete;

 private:
  std::vector<torch::Tensor> params_;
};

// A [rows, cols] float tensor viewing `data` (no copy; `data` must outlive it).
torch::Tensor ViewMatrix(const float* data, int64_t rows, int64_t cols);

}  // namespace rtdiff::agent

#endif  // RTDIFF_CLIENT_RL_AGENT_NETWORKS_H_
