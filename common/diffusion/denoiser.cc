#include "common/diffusion/denoiser.h"

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>

namespace rtdiff {
namespace {

torch::nn::Linear MakeLinear(int64_t in, int64_t out) {
  return torch::nn::Linear(torch::nn::LinearOptions(in, out).bias(true));
}

// out = bias + in · weightᵀ, in place into `out`.
void LinearInto(const torch::nn::Linear& layer, const torch::Tensor& in, torch::Tensor& out) {
  at::addmm_out(out, layer->bias, in, layer->weight.t());
}

}  // namespace

DenoiserImpl::DenoiserImpl(int64_t sample_dim, int64_t cond_dim, const DenoiserConfig& config,
                           uint64_t seed)
    : sample_dim_(sample_dim), cond_dim_(cond_dim), config_(config) {
  // Every initial value comes from a generator local to this call (thread-safe, reproducible).
  at::Generator gen = at::detail::createCPUGenerator(seed);
  fourier_weights_ =
      register_buffer("fourier_weights", torch::randn({config.fourier_dim / 2}, gen));
  time_in_ = register_module("time_in", MakeLinear(config.fourier_dim + 1, config.time_dim));
  time_out_ = register_module("time_out", MakeLinear(config.time_dim, config.time_dim));
  proj_ = register_module("proj", MakeLinear(sample_dim + cond_dim, config.time_dim));
  body_in_ = register_module("body_in", MakeLinear(config.time_dim, config.width));
  for (int64_t i = 0; i < config.depth; ++i) {
    blocks_.push_back(
        register_module("block" + std::to_string(i), MakeLinear(config.width, config.width)));
  }
  final_ = register_module("final", MakeLinear(config.width, sample_dim));
  // PyTorch's default Linear init: weight and bias ~ U(−1/√in, 1/√in).
  torch::NoGradGuard no_grad;
  for (const auto& layer : modules(/*include_self=*/false)) {
    if (auto* linear = layer->as<torch::nn::LinearImpl>()) {
      const double bound = 1.0 / std::sqrt(static_cast<double>(linear->options.in_features()));
      linear->weight.uniform_(-bound, bound, gen);
      linear->bias.uniform_(-bound, bound, gen);
    }
  }
}

torch::Tensor DenoiserImpl::FourierFeatures(const torch::Tensor& c_noise) const {
  const torch::Tensor t = c_noise.reshape({-1, 1});
  const torch::Tensor freqs = t * fourier_weights_.reshape({1, -1}) * (2.0 * M_PI);
  return torch::cat({t, freqs.sin(), freqs.cos()}, 1);
}

torch::Tensor DenoiserImpl::forward(const torch::Tensor& x, const torch::Tensor& c_noise,
                                    const torch::Tensor& cond) {
  const torch::Tensor input = cond_dim_ > 0 ? torch::cat({x, cond}, 1) : x;
  const torch::Tensor t = time_out_(torch::silu(time_in_(FourierFeatures(c_noise))));
  torch::Tensor h = body_in_(proj_(input) + t);
  for (auto& block : blocks_) h = h + block(torch::relu(h));
  return final_(torch::relu(h));
}

DenoiserWorkspace DenoiserImpl::MakeWorkspace(int64_t batch) const {
  const auto opts = torch::TensorOptions().dtype(torch::kFloat32);
  DenoiserWorkspace ws;
  ws.input = torch::zeros({batch, sample_dim_ + cond_dim_}, opts);
  ws.fourier = torch::empty({batch, config_.fourier_dim + 1}, opts);
  ws.time_hidden = torch::empty({batch, config_.time_dim}, opts);
  ws.projected = torch::empty({batch, config_.time_dim}, opts);
  ws.hidden = torch::empty({batch, config_.width}, opts);
  ws.activated = torch::empty({batch, config_.width}, opts);
  return ws;
}

void DenoiserImpl::SetCondition(DenoiserWorkspace& ws, const torch::Tensor& cond) const {
  if (cond_dim_ > 0) ws.input.narrow(1, sample_dim_, cond_dim_).copy_(cond);
}

void DenoiserImpl::ForwardInference(const torch::Tensor& x_scaled, const torch::Tensor& c_noise,
                                    DenoiserWorkspace& ws, torch::Tensor& out) const {
  ws.input.narrow(1, 0, sample_dim_).copy_(x_scaled);
  // Time embedding (tiny): [c, sin, cos] → Linear → SiLU → Linear, in the same operation order
  // as forward().
  ws.fourier.narrow(1, 0, 1).copy_(c_noise.reshape({-1, 1}));
  const int64_t half = config_.fourier_dim / 2;
  torch::Tensor freqs = ws.fourier.narrow(1, 1, half);
  at::mul_out(freqs, ws.fourier.narrow(1, 0, 1), fourier_weights_.reshape({1, -1}));
  freqs.mul_(2.0 * M_PI);
  ws.fourier.narrow(1, 1 + half, half).copy_(freqs).cos_();
  freqs.sin_();
  LinearInto(time_in_, ws.fourier, ws.time_hidden);
  torch::silu_(ws.time_hidden);
  LinearInto(time_out_, ws.time_hidden, ws.projected);
  // projected = proj(input) + t, accumulated in place (beta = 1).
  ws.projected.add_(proj_->bias);
  at::addmm_out(ws.projected, ws.projected, ws.input, proj_->weight.t());
  // The body, in torch::nn::Linear's layout (h = a · Wᵀ): bias added, then accumulated into by
  // addmm (beta = 1); ReLU via clamp_min_out. Of the alternatives in docs/performance.md, none
  // that keeps the weights as stored was reliably faster: the other ReLU kernels and bias
  // foldings are within noise, and the feature-major layout (hᵀ = W · aᵀ) wins by 10-18% at
  // some shapes but loses ~25% at others (batch 64).
  LinearInto(body_in_, ws.projected, ws.hidden);
  for (const auto& block : blocks_) {
    at::clamp_min_out(ws.activated, ws.hidden, 0.0);  // ReLU
    ws.hidden.add_(block->bias);
    at::addmm_out(ws.hidden, ws.hidden, ws.activated, block->weight.t());
  }
  at::clamp_min_out(ws.activated, ws.hidden, 0.0);
  LinearInto(final_, ws.activated, out);
}

std::vector<std::pair<int64_t, int64_t>> DenoiserImpl::LinearShapes() const {
  std::vector<std::pair<int64_t, int64_t>> shapes = {{config_.fourier_dim + 1, config_.time_dim},
                                                     {config_.time_dim, config_.time_dim},
                                                     {sample_dim_ + cond_dim_, config_.time_dim},
                                                     {config_.time_dim, config_.width}};
  for (int64_t i = 0; i < config_.depth; ++i) shapes.push_back({config_.width, config_.width});
  shapes.push_back({config_.width, sample_dim_});
  return shapes;
}

int64_t DenoiserImpl::MacsPerRow() const {
  int64_t macs = 0;
  for (const auto& [in, out] : LinearShapes()) macs += in * out;
  return macs;
}

}  // namespace rtdiff
