#include "common/synthesis_options.h"

#include "absl/strings/str_cat.h"

namespace rtdiff {

absl::StatusOr<RewardSource> ParseRewardSource(const std::string& name) {
  if (name == "model") return RewardSource::kModel;
  if (name == "env") return RewardSource::kEnv;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown reward source '", name, "'; valid: model, env"));
}

std::string RewardSourceName(RewardSource source) {
  return source == RewardSource::kModel ? "model" : "env";
}

absl::Status ValidateSynthesisOptions(const SynthesisOptions& o) {
  if (o.sampling_steps < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("steps must be >= 1 (or 0 for the checkpoint's default), got ",
                     o.sampling_steps));
  }
  if (!(o.dis_m > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("dis_m must be > 0, got ", o.dis_m));
  }
  if (o.noises_per_state < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("noises_per_state must be >= 1, got ", o.noises_per_state));
  }
  if (o.states_per_job < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("states_per_job must be >= 1, got ", o.states_per_job));
  }
  return absl::OkStatus();
}

}  // namespace rtdiff
