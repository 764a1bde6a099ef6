#include "common/ood/contrastive_encoder.h"

#include <ATen/CPUGeneratorImpl.h>

#include <chrono>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"

namespace rtdiff {
namespace {

absl::Status ValidateOptions(const ContrastiveEncoderOptions& o) {
  auto bad = [](const std::string& field, const std::string& rule, const auto& value) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be ", rule, ", got ", value));
  };
  if (o.hidden_dim < 1) return bad("hidden_dim", ">= 1", o.hidden_dim);
  if (o.embedding_dim < 2) return bad("embedding_dim", ">= 2", o.embedding_dim);
  if (o.steps < 1) return bad("steps", ">= 1", o.steps);
  if (o.batch_size < 2) return bad("batch_size", ">= 2", o.batch_size);
  if (!(o.temperature > 0) || !std::isfinite(o.temperature)) {
    return bad("temperature", "finite and > 0", o.temperature);
  }
  if (o.max_positive_offset < 1) return bad("max_positive_offset", ">= 1", o.max_positive_offset);
  if (!(o.learning_rate > 0) || !std::isfinite(o.learning_rate)) {
    return bad("learning_rate", "finite and > 0", o.learning_rate);
  }
  return absl::OkStatus();
}

// Draws (anchor, positive) row pairs: anchors uniformly over the rows of episodes with >= 2 rows,
// positives uniformly over the rows 1..max_offset steps away inside the anchor's episode.
class PairSampler {
 public:
  PairSampler(const std::vector<EpisodeRange>& episodes, int max_offset, uint64_t seed)
      : max_offset_(max_offset), rng_(seed) {
    for (const EpisodeRange& e : episodes) {
      if (e.length() < 2) continue;
      for (int64_t r = e.begin; r < e.end; ++r) {
        rows_.push_back(r);
        episode_of_row_.push_back(e);
      }
    }
  }

  bool empty() const { return rows_.empty(); }

  void Draw(int64_t count, std::vector<int64_t>* anchors, std::vector<int64_t>* positives) {
    anchors->resize(static_cast<size_t>(count));
    positives->resize(static_cast<size_t>(count));
    for (int64_t b = 0; b < count; ++b) {
      const size_t k = static_cast<size_t>(rng_.UniformInt(rows_.size()));
      const int64_t row = rows_[k];
      const EpisodeRange& e = episode_of_row_[k];
      const int64_t lo = std::max<int64_t>(e.begin - row, -max_offset_);
      const int64_t hi = std::min<int64_t>(e.end - 1 - row, max_offset_);
      // Offsets lo..hi without 0 (the episode has >= 2 rows, so at least one remains).
      int64_t offset = lo + static_cast<int64_t>(rng_.UniformInt(static_cast<uint64_t>(hi - lo)));
      if (offset >= 0) ++offset;
      (*anchors)[b] = row;
      (*positives)[b] = row + offset;
    }
  }

 private:
  int max_offset_;
  Rng rng_;
  std::vector<int64_t> rows_;
  std::vector<EpisodeRange> episode_of_row_;
};

torch::Tensor InfoNceLoss(const torch::Tensor& anchor_embedding,
                          const torch::Tensor& positive_embedding, double temperature) {
  namespace F = torch::nn::functional;
  const auto normalize = F::NormalizeFuncOptions().p(2).dim(1).eps(1e-8);
  const torch::Tensor a = F::normalize(anchor_embedding, normalize);
  const torch::Tensor p = F::normalize(positive_embedding, normalize);
  const torch::Tensor logits = torch::mm(a, p.t()) / temperature;
  const torch::Tensor target = torch::arange(logits.size(0), torch::kLong);
  return 0.5 * (F::cross_entropy(logits, target) + F::cross_entropy(logits.t(), target));
}

}  // namespace

ContrastiveEncoderImpl::ContrastiveEncoderImpl(int64_t input_dim, int64_t hidden_dim,
                                               int64_t embedding_dim, uint64_t seed) {
  at::Generator gen = at::detail::createCPUGenerator(seed);
  const int64_t widths[] = {input_dim, hidden_dim, hidden_dim, embedding_dim};
  torch::NoGradGuard no_grad;
  for (int i = 0; i < 3; ++i) {
    auto layer =
        register_module("linear" + std::to_string(i), torch::nn::Linear(widths[i], widths[i + 1]));
    // PyTorch's default Linear init, from the local generator: U(−1/√in, 1/√in).
    const double bound = 1.0 / std::sqrt(static_cast<double>(widths[i]));
    layer->weight.uniform_(-bound, bound, gen);
    layer->bias.uniform_(-bound, bound, gen);
    layers_.push_back(layer);
  }
}

torch::Tensor ContrastiveEncoderImpl::forward(const torch::Tensor& x) {
  torch::Tensor h = x;
  for (size_t i = 0; i < layers_.size(); ++i) {
    h = layers_[i](h);
    if (i + 1 < layers_.size()) h = torch::relu(h);
  }
  return h;
}

absl::StatusOr<std::vector<DenseLayer>> TrainContrastiveEncoder(
    const FloatMatrix& inputs, const std::vector<EpisodeRange>& episodes,
    const ContrastiveEncoderOptions& options, ContrastiveTrainingSummary* summary) {
  if (absl::Status s = ValidateOptions(options); !s.ok()) return s;
  if (inputs.rows == 0 || inputs.cols == 0) {
    return absl::InvalidArgumentError("inputs must be non-empty");
  }
  for (const EpisodeRange& e : episodes) {
    if (e.begin < 0 || e.end > inputs.rows || e.begin > e.end) {
      return absl::InvalidArgumentError(absl::StrCat("episodes: range [", e.begin, ", ", e.end,
                                                     ") is outside the ", inputs.rows, " inputs"));
    }
  }
  PairSampler sampler(episodes, options.max_positive_offset, MixSeed(options.seed, 1));
  if (sampler.empty()) {
    return absl::InvalidArgumentError("episodes: no episode has two or more rows to pair");
  }

  try {
    const auto start = std::chrono::steady_clock::now();
    ContrastiveEncoder encoder(inputs.cols, options.hidden_dim, options.embedding_dim,
                               MixSeed(options.seed, 0));
    // A view of the caller's rows; index_select copies each batch out of it.
    const torch::Tensor all = torch::from_blob(const_cast<float*>(inputs.data.data()),
                                               {inputs.rows, inputs.cols}, torch::kFloat32);
    torch::optim::Adam optimizer(encoder->parameters(),
                                 torch::optim::AdamOptions(options.learning_rate));
    std::vector<int64_t> anchors, positives;
    double recent_loss_sum = 0;
    const int recent_window = std::min(100, options.steps);
    ContrastiveTrainingSummary result;
    for (int step = 0; step < options.steps; ++step) {
      const double progress = static_cast<double>(step) / options.steps;
      const double lr = options.learning_rate * (0.1 + 0.9 * 0.5 * (1 + std::cos(M_PI * progress)));
      for (auto& group : optimizer.param_groups()) {
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
      }
      sampler.Draw(options.batch_size, &anchors, &positives);
      const torch::Tensor anchor_rows = all.index_select(0, torch::tensor(anchors, torch::kLong));
      const torch::Tensor positive_rows =
          all.index_select(0, torch::tensor(positives, torch::kLong));
      // One forward pass over both halves.
      const torch::Tensor embedding = encoder->forward(torch::cat({anchor_rows, positive_rows}));
      const torch::Tensor loss = InfoNceLoss(
          embedding.narrow(0, 0, options.batch_size),
          embedding.narrow(0, options.batch_size, options.batch_size), options.temperature);
      optimizer.zero_grad();
      loss.backward();
      optimizer.step();
      const double value = loss.item<double>();
      if (step == 0) result.first_loss = value;
      if (step >= options.steps - recent_window) recent_loss_sum += value;
    }
    result.final_loss = recent_loss_sum / recent_window;
    result.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (summary != nullptr) *summary = result;

    std::vector<DenseLayer> layers;
    for (const torch::nn::Linear& linear : encoder->layers()) {
      DenseLayer layer;
      layer.in = linear->options.in_features();
      layer.out = linear->options.out_features();
      const torch::Tensor w = linear->weight.detach().contiguous();
      const torch::Tensor b = linear->bias.detach().contiguous();
      layer.weight.resize(static_cast<size_t>(layer.in * layer.out));
      layer.bias.resize(static_cast<size_t>(layer.out));
      std::memcpy(layer.weight.data(), w.data_ptr<float>(), sizeof(float) * layer.weight.size());
      std::memcpy(layer.bias.data(), b.data_ptr<float>(), sizeof(float) * layer.bias.size());
      layers.push_back(std::move(layer));
    }
    return layers;
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("contrastive encoder training failed: ", e.what_without_backtrace()));
  }
}

}  // namespace rtdiff
