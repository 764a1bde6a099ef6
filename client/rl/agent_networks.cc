#include "client/rl/agent_networks.h"

#include <cmath>
#include <utility>

namespace rtdiff::agent {
namespace {

torch::Tensor UniformParameter(at::IntArrayRef shape, int64_t fan_in, at::Generator& gen) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(fan_in));
  torch::Tensor t = torch::empty(shape, torch::kFloat32);
  t.uniform_(-bound, bound, gen);
  return t.requires_grad_(true);
}

std::vector<torch::Tensor> DetachedCopies(const std::vector<torch::Tensor>& ts) {
  std::vector<torch::Tensor> out;
  out.reserve(ts.size());
  for (const torch::Tensor& t : ts) out.push_back(t.detach().clone());
  return out;
}

}  // namespace

Mlp::Mlp(const std::vector<int64_t>& sizes, at::Generator& gen) {
  for (size_t i = 0; i + 1 < sizes.size(); ++i) {
    weights_.push_back(UniformParameter({sizes[i], sizes[i + 1]}, sizes[i], gen));
    biases_.push_back(UniformParameter({sizes[i + 1]}, sizes[i], gen));
  }
}

torch::Tensor Mlp::Forward(const torch::Tensor& x) const {
  torch::Tensor h = x;
  for (size_t i = 0; i < weights_.size(); ++i) {
    h = torch::addmm(biases_[i], h, weights_[i]);
    if (i + 1 < weights_.size()) h = torch::relu(h);
  }
  return h;
}

std::vector<torch::Tensor> Mlp::parameters() const {
  std::vector<torch::Tensor> out;
  for (size_t i = 0; i < weights_.size(); ++i) {
    out.push_back(weights_[i]);
    out.push_back(biases_[i]);
  }
  return out;
}

Mlp Mlp::Clone() const {
  Mlp copy;
  copy.weights_ = DetachedCopies(weights_);
  copy.biases_ = DetachedCopies(biases_);
  return copy;
}

StackedMlp::StackedMlp(int64_t count, const std::vector<int64_t>& sizes, at::Generator& gen) {
  for (size_t i = 0; i + 1 < sizes.size(); ++i) {
    weights_.push_back(UniformParameter({count, sizes[i], sizes[i + 1]}, sizes[i], gen));
    biases_.push_back(UniformParameter({count, 1, sizes[i + 1]}, sizes[i], gen));
  }
}

torch::Tensor StackedMlp::Forward(const torch::Tensor& x) const {
  const int64_t count = weights_.front().size(0);
  torch::Tensor h = x.unsqueeze(0).expand({count, x.size(0), x.size(1)});
  for (size_t i = 0; i < weights_.size(); ++i) {
    h = torch::baddbmm(biases_[i], h, weights_[i]);
    if (i + 1 < weights_.size()) h = torch::relu(h);
  }
  return h;
}

torch::Tensor StackedMlp::ForwardMember(int64_t k, const torch::Tensor& x) const {
  torch::Tensor h = x;
  for (size_t i = 0; i < weights_.size(); ++i) {
    h = torch::addmm(biases_[i].select(0, k), h, weights_[i].select(0, k));
    if (i + 1 < weights_.size()) h = torch::relu(h);
  }
  return h;
}

std::vector<torch::Tensor> StackedMlp::parameters() const {
  std::vector<torch::Tensor> out;
  for (size_t i = 0; i < weights_.size(); ++i) {
    out.push_back(weights_[i]);
    out.push_back(biases_[i]);
  }
  return out;
}

StackedMlp StackedMlp::Clone() const {
  StackedMlp copy;
  copy.weights_ = DetachedCopies(weights_);
  copy.biases_ = DetachedCopies(biases_);
  return copy;
}

void SoftUpdate(const std::vector<torch::Tensor>& target, const std::vector<torch::Tensor>& source,
                double tau) {
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < target.size(); ++i) target[i].lerp_(source[i], tau);
}

FrozenParameters::FrozenParameters(std::vector<torch::Tensor> params) : params_(std::move(params)) {
  for (torch::Tensor& p : params_) p.requires_grad_(false);
}

FrozenParameters::~FrozenParameters() {
  for (torch::Tensor& p : params_) p.requires_grad_(true);
}

torch::Tensor ViewMatrix(const float* data, int64_t rows, int64_t cols) {
  return torch::from_blob(const_cast<float*>(data), {rows, cols}, torch::kFloat32);
}

}  // namespace rtdiff::agent
