#include "common/model/diffusion_config.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

absl::Status AtLeast(const char* field, int64_t value, int64_t minimum) {
  if (value < minimum) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must be >= ", minimum, ", got ", value));
  }
  return absl::OkStatus();
}

absl::Status Positive(const char* field, double value) {
  if (!(value > 0) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be > 0, got ", value));
  }
  return absl::OkStatus();
}

constexpr int64_t kMaxTimeDim = 4096;

}  // namespace

int64_t DefaultTimeDim(const WindowLayout& layout) {
  constexpr int64_t kSynthErTimeDim = 128;
  const int64_t input = layout.sample_dim() + layout.cond_dim();
  const int64_t rounded = (input + kSynthErTimeDim - 1) / kSynthErTimeDim * kSynthErTimeDim;
  return std::clamp(rounded, kSynthErTimeDim, kMaxTimeDim);
}

absl::Status ValidateModelSpec(const ModelSpec& spec) {
  for (auto [field, value, minimum] :
       {std::tuple{"obs_dim", spec.layout.obs_dim, int64_t{1}},
        std::tuple{"action_dim", spec.layout.action_dim, int64_t{0}},
        std::tuple{"width", spec.net.width, int64_t{1}},
        std::tuple{"depth", spec.net.depth, int64_t{0}},
        std::tuple{"time_dim", spec.net.time_dim, int64_t{1}},
        std::tuple{"fourier_dim", spec.net.fourier_dim, int64_t{2}},
        std::tuple{"sampling_steps", spec.edm.sampling_steps, int64_t{1}}}) {
    if (auto s = AtLeast(field, value, minimum); !s.ok()) return s;
  }
  // Upper bounds keep a corrupt or hostile manifest from asking for absurd allocations.
  for (auto [field, value, maximum] :
       {std::tuple{"width", spec.net.width, int64_t{16384}},
        std::tuple{"depth", spec.net.depth, int64_t{64}},
        std::tuple{"time_dim", spec.net.time_dim, kMaxTimeDim},
        std::tuple{"fourier_dim", spec.net.fourier_dim, int64_t{1024}},
        std::tuple{"horizon", spec.layout.horizon, int64_t{4096}},
        std::tuple{"obs_dim", spec.layout.obs_dim, int64_t{4096}},
        std::tuple{"action_dim", spec.layout.action_dim, int64_t{4096}}}) {
    if (value > maximum) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, " must be <= ", maximum, ", got ", value));
    }
  }
  if (spec.net.fourier_dim % 2 != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("fourier_dim must be even, got ", spec.net.fourier_dim));
  }
  if (spec.layout.direction == Direction::kTransition) {
    if (spec.layout.horizon != 0) {
      return absl::InvalidArgumentError("horizon must be 0 for the transition direction");
    }
  } else if (auto s = AtLeast("horizon", spec.layout.horizon, 1); !s.ok()) {
    return s;
  }
  for (auto [field, value] :
       {std::tuple{"sigma_data", spec.edm.sigma_data}, std::tuple{"sigma_min", spec.edm.sigma_min},
        std::tuple{"sigma_max", spec.edm.sigma_max}, std::tuple{"rho", spec.edm.rho},
        std::tuple{"p_std", spec.edm.p_std}, std::tuple{"s_noise", spec.edm.s_noise}}) {
    if (auto s = Positive(field, value); !s.ok()) return s;
  }
  if (spec.edm.sigma_min >= spec.edm.sigma_max) {
    return absl::InvalidArgumentError("sigma_min must be < sigma_max");
  }
  if (auto s = ValidateWindowEncoding(spec.encoding); !s.ok()) return s;
  if (spec.edm.s_churn < 0) return absl::InvalidArgumentError("s_churn must be >= 0");
  return absl::OkStatus();
}

}  // namespace rtdiff
