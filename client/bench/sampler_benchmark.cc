#include "client/bench/sampler_benchmark.h"

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <memory>
#include <new>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/diffusion/diffusion_model.h"
#include "common/diffusion/diffusion_model_internal.h"
#include "common/diffusion/edm.h"
#include "common/runtime/compute_threads.h"

namespace rtdiff {
namespace {

constexpr int64_t kDefaultSamplingSteps = 128;

double SecondsOf(const std::function<void()>& fn) {
  const auto start = std::chrono::steady_clock::now();
  fn();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

absl::Status Validate(const SamplerBenchOptions& o) {
  for (auto [field, value] :
       {std::pair{"width", o.width}, std::pair{"depth", o.depth}, std::pair{"batch", o.batch},
        std::pair{"horizon", o.horizon}, std::pair{"obs_dim", o.obs_dim},
        std::pair{"steps", o.steps}, std::pair{"repeats", o.repeats},
        std::pair{"training_steps", o.training_steps}}) {
    if (value < 1) {
      return absl::InvalidArgumentError(absl::StrCat(field, " must be >= 1, got ", value));
    }
  }
  if (o.action_dim < 0) {
    return absl::InvalidArgumentError(absl::StrCat("action_dim must be >= 0, got ", o.action_dim));
  }
  return absl::OkStatus();
}

// Restores LibTorch's intra-op thread count on scope exit.
class IntraOpThreadsOverride {
 public:
  explicit IntraOpThreadsOverride(int threads) : saved_(at::get_num_threads()) {
    if (threads > 0) at::set_num_threads(threads);
  }
  ~IntraOpThreadsOverride() { at::set_num_threads(saved_); }
  IntraOpThreadsOverride(const IntraOpThreadsOverride&) = delete;
  IntraOpThreadsOverride& operator=(const IntraOpThreadsOverride&) = delete;

 private:
  int saved_;
};

// The denoiser's tensors by layer, in LinearShapes() order, for re-implementing its forward pass.
struct NetTensors {
  std::vector<torch::Tensor> weight, bias;  // weight [out, in], as torch::nn::Linear stores it
  torch::Tensor fourier;                    // [fourier_dim / 2]
  int64_t depth = 0;
};

NetTensors ExtractTensors(const DenoiserImpl& net, int64_t depth) {
  auto params = net.named_parameters();
  auto buffers = net.named_buffers();
  NetTensors t;
  t.depth = depth;
  std::vector<std::string> names = {"time_in", "time_out", "proj", "body_in"};
  for (int64_t i = 0; i < depth; ++i) names.push_back(absl::StrCat("block", i));
  names.push_back("final");
  for (const std::string& name : names) {
    t.weight.push_back(params[name + ".weight"]);
    t.bias.push_back(params[name + ".bias"]);
  }
  t.fourier = buffers["fourier_weights"];
  return t;
}

// A forward pass written out over raw tensors, with choices for the hot part (the body: the
// residual blocks and the final layer). Computes the same function as DenoiserImpl::forward.
struct Variant {
  enum class Layout {
    kRowMajor,      // body activations [B, W]: h = a · weightᵀ (torch::nn::Linear's; shipped)
    kFeatureMajor,  // body activations [W, B]: hᵀ = weight · aᵀ
  };
  enum class Bias { kAddThenAccumulate, kAddmmIntoTempThenAdd };
  enum class Relu { kClampMinOut, kReluOut, kThresholdOut, kCopyThenReluInPlace };
  Layout layout = Layout::kRowMajor;
  Bias bias = Bias::kAddThenAccumulate;
  Relu relu = Relu::kClampMinOut;
  bool pretransposed = false;     // row-major with contiguous Wᵀ copies instead of views
  bool skip_elementwise = false;  // body as a bare mm_out chain: no bias, no ReLU (a bound)
};

class RawForward {
 public:
  RawForward(const NetTensors& t, Variant v, int64_t batch, int64_t sample_dim, int64_t cond_dim)
      : t_(t), v_(v) {
    for (const auto& w : t.weight) wt_.push_back(v.pretransposed ? w.t().contiguous() : w.t());
    for (const auto& b : t.bias) bias_column_.push_back(b.reshape({-1, 1}));
    const auto opts = torch::TensorOptions().dtype(torch::kFloat32);
    const int64_t time_dim = t.weight[1].size(0), width = t.weight[3].size(0);
    const bool rows = v.layout == Variant::Layout::kRowMajor;
    input_ = torch::randn({batch, sample_dim + cond_dim}, opts);
    c_noise_ = torch::randn({batch, 1}, opts);
    fourier_ = torch::empty({batch, t.weight[0].size(1)}, opts);
    time_hidden_ = torch::empty({batch, time_dim}, opts);
    projected_ = torch::empty({batch, time_dim}, opts);
    hidden_ = rows ? torch::empty({batch, width}, opts) : torch::empty({width, batch}, opts);
    activated_ = torch::empty_like(hidden_);
    temp_ = torch::empty_like(hidden_);
    out_ = torch::empty({batch, sample_dim}, opts);
  }

  void operator()() {
    const int64_t half = t_.fourier.size(0);
    fourier_.narrow(1, 0, 1).copy_(c_noise_);
    torch::Tensor freqs = fourier_.narrow(1, 1, half);
    at::mul_out(freqs, c_noise_, t_.fourier.reshape({1, -1}));
    freqs.mul_(2.0 * M_PI);
    fourier_.narrow(1, 1 + half, half).copy_(freqs).cos_();
    freqs.sin_();
    at::addmm_out(time_hidden_, t_.bias[0], fourier_, wt_[0]);
    torch::silu_(time_hidden_);
    at::addmm_out(projected_, t_.bias[1], time_hidden_, wt_[1]);
    projected_.add_(t_.bias[2]);
    at::addmm_out(projected_, projected_, input_, wt_[2]);
    const size_t last = static_cast<size_t>(4 + t_.depth);
    if (v_.layout == Variant::Layout::kRowMajor) {
      at::addmm_out(hidden_, t_.bias[3], projected_, wt_[3]);
    } else {
      at::addmm_out(hidden_, bias_column_[3], t_.weight[3], projected_.t());
    }
    for (size_t layer = 4; layer < last; ++layer) Block(layer);
    if (v_.skip_elementwise) {
      const bool rows = v_.layout == Variant::Layout::kRowMajor;
      at::mm_out(out_, rows ? hidden_ : hidden_.t(), wt_[last]);
      return;
    }
    Relu(hidden_, activated_);
    if (v_.layout == Variant::Layout::kRowMajor) {
      at::addmm_out(out_, t_.bias[last], activated_, wt_[last]);
    } else {
      at::addmm_out(out_, t_.bias[last], activated_.t(), wt_[last]);
    }
  }

 private:
  void Block(size_t layer) {
    const bool rows = v_.layout == Variant::Layout::kRowMajor;
    const torch::Tensor& bias = rows ? t_.bias[layer] : bias_column_[layer];
    if (v_.skip_elementwise) {
      if (rows) {
        at::mm_out(activated_, hidden_, wt_[layer]);
      } else {
        at::mm_out(activated_, t_.weight[layer], hidden_);
      }
      std::swap(hidden_, activated_);
      return;
    }
    Relu(hidden_, activated_);
    if (v_.bias == Variant::Bias::kAddThenAccumulate) {
      hidden_.add_(bias);
      if (rows) {
        at::addmm_out(hidden_, hidden_, activated_, wt_[layer]);
      } else {
        at::addmm_out(hidden_, hidden_, t_.weight[layer], activated_);
      }
    } else {
      if (rows) {
        at::addmm_out(temp_, bias, activated_, wt_[layer]);
      } else {
        at::addmm_out(temp_, bias, t_.weight[layer], activated_);
      }
      hidden_.add_(temp_);
    }
  }

  void Relu(const torch::Tensor& in, torch::Tensor& out) const {
    switch (v_.relu) {
      case Variant::Relu::kClampMinOut:
        at::clamp_min_out(out, in, 0.0);
        break;
      case Variant::Relu::kReluOut:
        at::relu_out(out, in);
        break;
      case Variant::Relu::kThresholdOut:
        at::threshold_out(out, in, 0.0, 0.0);
        break;
      case Variant::Relu::kCopyThenReluInPlace:
        out.copy_(in).relu_();
        break;
    }
  }

  const NetTensors& t_;
  Variant v_;
  std::vector<torch::Tensor> wt_;           // per layer: Wᵀ (view, or a contiguous copy)
  std::vector<torch::Tensor> bias_column_;  // per layer: bias as [out, 1]
  torch::Tensor input_, c_noise_, fourier_, time_hidden_, projected_, hidden_, activated_, temp_,
      out_;
};

// Best-of-repeats timer for several measurements interleaved round-robin.
class InterleavedTimer {
 public:
  size_t Add(std::function<void()> fn) {
    fns_.push_back(std::move(fn));
    best_.push_back(std::numeric_limits<double>::infinity());
    return fns_.size() - 1;
  }
  void Run(int64_t repeats) {
    for (auto& fn : fns_) fn();  // warm-up: allocator, BLAS thread pool, caches
    for (int64_t r = 0; r < repeats; ++r) {
      for (size_t i = 0; i < fns_.size(); ++i) best_[i] = std::min(best_[i], SecondsOf(fns_[i]));
    }
  }
  double Best(size_t index) const { return best_[index]; }

 private:
  std::vector<std::function<void()>> fns_;
  std::vector<double> best_;
};

ModelSpec BenchSpec(const SamplerBenchOptions& o) {
  ModelSpec spec;
  spec.env_name = "benchmark";
  spec.layout.direction = Direction::kReverse;
  spec.layout.obs_dim = o.obs_dim;
  spec.layout.action_dim = o.action_dim;
  spec.layout.horizon = o.horizon;
  spec.net.width = o.width;
  spec.net.depth = o.depth;
  spec.net.time_dim = DefaultTimeDim(spec.layout);  // what `rtdiff train` builds
  return spec;
}

NormalizerStats IdentityStats(const SamplerBenchOptions& o) {
  NormalizerStats stats;
  stats.obs_mean.assign(static_cast<size_t>(o.obs_dim), 0.0f);
  stats.obs_std.assign(static_cast<size_t>(o.obs_dim), 1.0f);
  stats.action_mean.assign(static_cast<size_t>(o.action_dim), 0.0f);
  stats.action_std.assign(static_cast<size_t>(o.action_dim), 1.0f);
  stats.delta_mean.assign(static_cast<size_t>(o.obs_dim), 0.0f);
  stats.delta_std.assign(static_cast<size_t>(o.obs_dim), 1.0f);
  stats.reward_std = 1.0f;
  stats.terminal_std = 1.0f;
  return stats;
}

// The roof's operands: for every LinearShapes() entry, a weight W [out, in] as torch::nn::Linear
// stores it, its contiguous transpose, and inputs and outputs in both activation layouts.
struct MmOperands {
  std::vector<torch::Tensor> in, in_t, weight, weight_t, out, out_t;

  MmOperands(const std::vector<std::pair<int64_t, int64_t>>& shapes, int64_t batch,
             at::Generator& gen) {
    const auto opts = torch::TensorOptions().dtype(torch::kFloat32);
    for (const auto& [rows_in, rows_out] : shapes) {
      in.push_back(torch::randn({batch, rows_in}, gen, opts));
      in_t.push_back(torch::randn({rows_in, batch}, gen, opts));
      weight.push_back(torch::randn({rows_out, rows_in}, gen, opts));
      weight_t.push_back(weight.back().t().contiguous());
      out.push_back(torch::empty({batch, rows_out}, opts));
      out_t.push_back(torch::empty({rows_out, batch}, opts));
    }
  }
  // One pass over the layers in `layout`.
  void Pass(MmLayout layout) {
    for (size_t k = 0; k < in.size(); ++k) {
      switch (layout) {
        case MmLayout::kRowMajor:
          at::mm_out(out[k], in[k], weight[k].t());
          break;
        case MmLayout::kPretransposed:
          at::mm_out(out[k], in[k], weight_t[k]);
          break;
        case MmLayout::kFeatureMajor:
          at::mm_out(out_t[k], weight[k], in_t[k]);
          break;
      }
    }
  }
};

constexpr MmLayout kMmLayouts[] = {MmLayout::kRowMajor, MmLayout::kPretransposed,
                                   MmLayout::kFeatureMajor};

// Times the formulations one forward pass at a time, round-robin over many rounds, against a
// one-pass mm reference timed the same way: every entry sees the same machine load.
std::vector<FormulationTiming> TimeFormulations(DenoiserImpl& net, const ModelSpec& spec,
                                                const SamplerBenchOptions& o, int64_t evaluations,
                                                double flops_per_eval, MmOperands& mm,
                                                at::Generator& gen) {
  const auto opts = torch::TensorOptions().dtype(torch::kFloat32);
  const int64_t dim = spec.layout.sample_dim(), cdim = spec.layout.cond_dim();
  DenoiserWorkspace ws = net.MakeWorkspace(o.batch);
  const torch::Tensor x_scaled = torch::randn({o.batch, dim}, gen, opts);
  const torch::Tensor c_noise = torch::randn({o.batch}, gen, opts);
  const torch::Tensor cond = torch::randn({o.batch, cdim}, gen, opts);
  torch::Tensor net_out = torch::empty({o.batch, dim}, opts);
  net.SetCondition(ws, cond);
  const NetTensors tensors = ExtractTensors(net, o.depth);

  using L = Variant::Layout;
  using Relu = Variant::Relu;
  const Variant::Bias add = Variant::Bias::kAddThenAccumulate;
  const Variant::Bias temp = Variant::Bias::kAddmmIntoTempThenAdd;
  const std::vector<std::pair<std::string, Variant>> variants = {
      {"row-major: bias add_ + addmm beta=1, clamp_min_out", {L::kRowMajor}},
      {"row-major: addmm(tmp, bias) + add_", {L::kRowMajor, temp}},
      {"row-major: ReLU relu_out", {L::kRowMajor, add, Relu::kReluOut}},
      {"row-major: ReLU threshold_out", {L::kRowMajor, add, Relu::kThresholdOut}},
      {"row-major: ReLU copy_ + relu_", {L::kRowMajor, add, Relu::kCopyThenReluInPlace}},
      {"row-major: weights pre-transposed (copies)", {L::kRowMajor, add, Relu::kClampMinOut, true}},
      {"row-major: bare mm chain (no bias/ReLU; a bound)",
       {L::kRowMajor, add, Relu::kClampMinOut, false, true}},
      {"feature-major: bias add_ + addmm beta=1, clamp_min_out", {L::kFeatureMajor}},
      {"feature-major: addmm(tmp, bias) + add_", {L::kFeatureMajor, temp}},
      {"feature-major: bare mm chain (no bias/ReLU; a bound)",
       {L::kFeatureMajor, add, Relu::kClampMinOut, false, true}},
  };
  std::vector<std::unique_ptr<RawForward>> raw;
  std::vector<std::string> names;
  InterleavedTimer timer;
  for (MmLayout layout : kMmLayouts) {
    names.push_back(absl::StrCat("mm, one pass, ", MmLayoutName(layout)));
    timer.Add([&mm, layout] { mm.Pass(layout); });
  }
  names.push_back("DenoiserImpl::ForwardInference (shipped)");
  names.push_back("DenoiserImpl::forward (autograd ops, allocating)");
  timer.Add([&] { net.ForwardInference(x_scaled, c_noise, ws, net_out); });
  timer.Add([&] { net.forward(x_scaled, c_noise, cond); });
  for (const auto& [name, variant] : variants) {
    raw.push_back(std::make_unique<RawForward>(tensors, variant, o.batch, dim, cdim));
    names.push_back(name);
    timer.Add([fwd = raw.back().get()] { (*fwd)(); });
  }
  timer.Run(o.repeats * evaluations);
  const double roof = std::min({timer.Best(0), timer.Best(1), timer.Best(2)});
  std::vector<FormulationTiming> timings;
  for (size_t i = 0; i < names.size(); ++i) {
    FormulationTiming f;
    f.name = names[i];
    f.ms_per_eval = timer.Best(i) * 1e3;
    f.gflops = flops_per_eval / timer.Best(i) / 1e9;
    f.roof_ratio = roof / timer.Best(i);
    timings.push_back(f);
  }
  return timings;
}

// Best time of one optimiser step on a fresh model, the trainer's step: zero_grad, EDM loss,
// backward, gradient clipping, AdamW.
absl::StatusOr<double> TimeTrainingStep(const ModelSpec& spec, const NormalizerStats& stats,
                                        const SamplerBenchOptions& o) {
  c10::InferenceMode no_inference(false);
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<DiffusionModel> model,
                          DiffusionModel::Create(spec, stats, MixSeed(o.seed, 5)));
  Denoiser& net = DiffusionModelAccess::Net(*model);
  net->train();
  torch::optim::AdamW optimizer(net->parameters(),
                                torch::optim::AdamWOptions(3e-4).betas({0.9, 0.99}));
  at::Generator gen = at::detail::createCPUGenerator(MixSeed(o.seed, 6));
  const int64_t cdim = spec.layout.cond_dim();
  const torch::Tensor x0 = torch::randn({o.batch, spec.layout.sample_dim()}, gen);
  const torch::Tensor cond = x0.narrow(1, 0, cdim).clone();
  InterleavedTimer timer;
  timer.Add([&] {
    optimizer.zero_grad();
    torch::Tensor loss = EdmLoss(net, spec.edm, x0, cond, cdim, gen);
    loss.backward();
    torch::nn::utils::clip_grad_norm_(net->parameters(), 1.0);
    optimizer.step();
  });
  timer.Run(o.repeats * o.training_steps);
  return timer.Best(0);
}

absl::StatusOr<SamplerBenchResult> RunUnchecked(const SamplerBenchOptions& o) {
  const ModelSpec spec = BenchSpec(o);
  const NormalizerStats stats = IdentityStats(o);
  RTDIFF_ASSIGN_OR_RETURN(std::unique_ptr<DiffusionModel> model,
                          DiffusionModel::Create(spec, stats, MixSeed(o.seed, 1)));
  DenoiserImpl& net = *DiffusionModelAccess::Net(*model);

  SamplerBenchResult r;
  r.options = o;
  r.sample_dim = spec.layout.sample_dim();
  r.macs_per_row = net.MacsPerRow();
  r.evaluations = 2 * o.steps - 1;
  r.threads = ConfiguredComputeThreads();
  r.torch_intra_op_threads = at::get_num_threads();
  r.blas_threads = BlasThreadCount();
  r.blas = BlasDescription();
  const double flops_per_eval = 2.0 * static_cast<double>(r.macs_per_row * o.batch);
  const double flops = flops_per_eval * static_cast<double>(r.evaluations);

  FloatMatrix conditions(o.batch, spec.layout.cond_dim());
  Rng rng(MixSeed(o.seed, 2));
  for (float& v : conditions.data) v = static_cast<float>(rng.Normal());
  DiffusionModel::SampleOptions sample_options;
  sample_options.steps = o.steps;
  sample_options.seed = MixSeed(o.seed, 3);
  absl::Status sample_status;

  c10::InferenceMode inference;
  at::Generator gen = at::detail::createCPUGenerator(MixSeed(o.seed, 4));
  MmOperands mm(net.LinearShapes(), o.batch, gen);
  // Sampling runs and the roof in units of the same size (`evaluations` passes), interleaved.
  InterleavedTimer timer;
  timer.Add([&] {
    absl::StatusOr<FloatMatrix> out = model->Sample(conditions, sample_options);
    if (!out.ok() && sample_status.ok()) sample_status = out.status();
  });
  for (MmLayout layout : kMmLayouts) {
    timer.Add([&mm, &r, layout] {
      for (int64_t e = 0; e < r.evaluations; ++e) mm.Pass(layout);
    });
  }
  timer.Run(o.repeats);
  RTDIFF_RETURN_IF_ERROR(sample_status);

  r.seconds = timer.Best(0);
  r.mm_seconds = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < std::size(kMmLayouts); ++i) {
    const double seconds = timer.Best(1 + i);
    r.mm_layouts.push_back({kMmLayouts[i], flops / seconds / 1e9});
    r.mm_seconds = std::min(r.mm_seconds, seconds);
  }
  r.gflops = flops / r.seconds / 1e9;
  r.mm_gflops = flops / r.mm_seconds / 1e9;
  r.roof_ratio = r.gflops / r.mm_gflops;
  r.trajectories_per_s = static_cast<double>(o.batch) / r.seconds;
  const double seconds_per_eval = r.seconds / static_cast<double>(r.evaluations);
  r.trajectories_per_s_at_128_steps =
      static_cast<double>(o.batch) / (seconds_per_eval * (2 * kDefaultSamplingSteps - 1));

  if (o.formulations) {
    r.formulations = TimeFormulations(net, spec, o, r.evaluations, flops_per_eval, mm, gen);
  }
  if (o.training) {
    RTDIFF_ASSIGN_OR_RETURN(r.training_step_seconds, TimeTrainingStep(spec, stats, o));
    r.training_gflops = 3.0 * flops_per_eval / r.training_step_seconds / 1e9;
    r.training_roof_ratio = r.training_gflops / r.mm_gflops;
  }
  return r;
}

}  // namespace

std::string MmLayoutName(MmLayout layout) {
  switch (layout) {
    case MmLayout::kRowMajor:
      return "row-major y = x W^T (W^T a view)";
    case MmLayout::kPretransposed:
      return "row-major y = x W^T (W^T contiguous)";
    case MmLayout::kFeatureMajor:
      return "feature-major y^T = W x^T";
  }
  return "?";
}

absl::StatusOr<SamplerBenchResult> RunSamplerBenchmark(const SamplerBenchOptions& options) {
  RTDIFF_RETURN_IF_ERROR(Validate(options));
  try {
    IntraOpThreadsOverride threads(options.intra_op_threads);
    return RunUnchecked(options);
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("LibTorch failed in the sampler benchmark: ", e.what_without_backtrace()));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat("out of memory in the sampler benchmark (width ", options.width, ", batch ",
                     options.batch, ")"));
  }
}

}  // namespace rtdiff
