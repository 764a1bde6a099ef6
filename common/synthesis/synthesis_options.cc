#include "common/synthesis/synthesis_options.h"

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
    return absl::InvalidArgumentError(absl::StrCat(
        "steps must be >= 1 (or 0 for the checkpoint's default), got ", o.sampling_steps));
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

absl::Status OodDetectorMissingError(const std::string& subject) {
  return absl::FailedPreconditionError(
      absl::StrCat(subject,
                   " has no OOD detector (ood_detector.bin), but option `ood_truncation` "
                   "is on: retrain with a detector, or turn `ood_truncation` off"));
}

int64_t JobInitialStateRow(int64_t job_index, int64_t states_per_job, int64_t i, int64_t rows) {
  // Every factor is reduced mod rows first, so no product exceeds (rows − 1)² < 2^63 for
  // rows < 2^31; for larger counts (never accepted by admission) the sum is reduced as well.
  const int64_t first = ((job_index % rows) * (states_per_job % rows)) % rows;
  return (first + i % rows) % rows;
}

}  // namespace rtdiff
