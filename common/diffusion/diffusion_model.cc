#include "common/diffusion/diffusion_model.h"

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <cstring>
#include <map>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/diffusion/diffusion_model_internal.h"
#include "common/diffusion/edm.h"

namespace rtdiff {

struct DiffusionModel::Impl {
  Impl(ModelSpec s, Normalizer n, Denoiser d)
      : spec(std::move(s)), normalizer(std::move(n)), net(std::move(d)) {}
  ModelSpec spec;
  Normalizer normalizer;
  Denoiser net;
};

Denoiser& DiffusionModelAccess::Net(DiffusionModel& model) { return model.impl_->net; }
const Denoiser& DiffusionModelAccess::Net(const DiffusionModel& model) { return model.impl_->net; }

absl::StatusOr<std::unique_ptr<DiffusionModel>> DiffusionModel::Create(const ModelSpec& spec,
                                                                       const NormalizerStats& stats,
                                                                       uint64_t init_seed) {
  RTDIFF_RETURN_IF_ERROR(ValidateModelSpec(spec));
  RTDIFF_ASSIGN_OR_RETURN(Normalizer normalizer,
                          Normalizer::FromStats(stats, spec.layout, spec.encoding));
  try {
    Denoiser net(spec.layout.sample_dim(), spec.layout.cond_dim(), spec.net, init_seed);
    return std::unique_ptr<DiffusionModel>(
        new DiffusionModel(std::make_unique<Impl>(spec, std::move(normalizer), std::move(net))));
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("LibTorch failed building the denoiser: ", e.what_without_backtrace()));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(absl::StrCat("out of memory building a denoiser of width ",
                                                     spec.net.width, " and depth ",
                                                     spec.net.depth));
  }
}

DiffusionModel::DiffusionModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DiffusionModel::~DiffusionModel() = default;

const ModelSpec& DiffusionModel::spec() const { return impl_->spec; }
const Normalizer& DiffusionModel::normalizer() const { return impl_->normalizer; }

int64_t DiffusionModel::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->net->parameters()) n += p.numel();
  return n;
}

FloatMatrix DiffusionModel::DrawInitialNoise(int64_t rows, uint64_t seed) const {
  const int64_t dim = impl_->spec.layout.sample_dim();
  at::Generator gen = at::detail::createCPUGenerator(MixSeed(seed, 1));
  c10::InferenceMode inference;
  const torch::Tensor noise = torch::randn({rows, dim}, gen);
  FloatMatrix out(rows, dim);
  std::memcpy(out.data.data(), noise.data_ptr<float>(), sizeof(float) * out.data.size());
  return out;
}

absl::StatusOr<FloatMatrix> DiffusionModel::Sample(const FloatMatrix& conditions,
                                                   const SampleOptions& options) const {
  const WindowLayout& layout = impl_->spec.layout;
  const int64_t rows = conditions.rows, dim = layout.sample_dim(), cdim = layout.cond_dim();
  if (conditions.cols != cdim) {
    return absl::InvalidArgumentError(absl::StrCat("conditions have ", conditions.cols,
                                                   " columns, expected ", cdim,
                                                   " (the model's state dimension)"));
  }
  if (rows <= 0) return absl::InvalidArgumentError("no samples requested (0 rows)");
  for (float v : conditions.data) {
    if (!std::isfinite(v)) return absl::InvalidArgumentError("conditions hold a non-finite value");
  }
  const int64_t steps = options.steps > 0 ? options.steps : impl_->spec.edm.sampling_steps;
  try {
    c10::InferenceMode inference;
    FloatMatrix initial = options.initial_noise != nullptr ? *options.initial_noise
                                                           : DrawInitialNoise(rows, options.seed);
    if (initial.rows != rows || initial.cols != dim) {
      return absl::InvalidArgumentError(absl::StrCat("initial noise is [", initial.rows, ", ",
                                                     initial.cols, "], expected [", rows, ", ", dim,
                                                     "]"));
    }
    HeunSamplerInputs in;
    in.initial_noise = torch::from_blob(initial.data.data(), {rows, dim}, torch::kFloat32);
    FloatMatrix cond_norm = conditions;
    if (cdim > 0) {
      impl_->normalizer.NormalizeConds(cond_norm.data.data(), rows);
      in.cond = torch::from_blob(cond_norm.data.data(), {rows, cdim}, torch::kFloat32);
      in.inpaint = in.cond;  // column 0's state is the first cond_dim coordinates
    }
    at::Generator churn = at::detail::createCPUGenerator(MixSeed(options.seed, 2));
    in.churn_generator = &churn;
    in.noise_group = options.noise_group;
    in.steps = steps;
    in.cancel = options.cancel;
    in.on_step = options.on_step;
    RTDIFF_ASSIGN_OR_RETURN(torch::Tensor x, HeunSample(*impl_->net, impl_->spec.edm, in));
    FloatMatrix out(rows, dim);
    std::memcpy(out.data.data(), x.contiguous().data_ptr<float>(), sizeof(float) * out.data.size());
    // Column 0's state comes out as the given condition bit for bit (the in-painted s0).
    impl_->normalizer.DecodeSamples(out.data.data(), rows,
                                    cdim > 0 ? conditions.data.data() : nullptr);
    return out;
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat("LibTorch failed while sampling: ", e.what_without_backtrace()));
  }
}

absl::Status DiffusionModel::SaveWeights(const std::string& path) const {
  try {
    torch::serialize::OutputArchive archive;
    impl_->net->save(archive);
    archive.save_to(path);
    return absl::OkStatus();
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat(path, ": cannot save weights: ", e.what_without_backtrace()));
  }
}

absl::Status DiffusionModel::LoadWeights(const std::string& path) {
  // Record the shapes this spec implies, load, then verify: LibTorch's archive reader silently
  // adopts whatever shape the file has.
  std::map<std::string, std::vector<int64_t>> expected;
  for (const auto& item : impl_->net->named_parameters()) {
    expected[item.key()] = item.value().sizes().vec();
  }
  for (const auto& item : impl_->net->named_buffers()) {
    expected[item.key()] = item.value().sizes().vec();
  }
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path);
    impl_->net->load(archive);
  } catch (const c10::Error& e) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": cannot load weights: ", e.what_without_backtrace()));
  }
  auto check = [&](const std::string& name, const torch::Tensor& t) -> absl::Status {
    const auto& want = expected[name];
    if (t.sizes().vec() != want) {
      return absl::FailedPreconditionError(
          absl::StrCat(path, ": tensor '", name, "' has shape ", c10::str(t.sizes()), ", expected ",
                       c10::str(c10::IntArrayRef(want)),
                       " (the dims in the manifest disagree with the weights)"));
    }
    return absl::OkStatus();
  };
  for (const auto& item : impl_->net->named_parameters()) {
    RTDIFF_RETURN_IF_ERROR(check(item.key(), item.value()));
  }
  for (const auto& item : impl_->net->named_buffers()) {
    RTDIFF_RETURN_IF_ERROR(check(item.key(), item.value()));
  }
  return absl::OkStatus();
}

}  // namespace rtdiff
