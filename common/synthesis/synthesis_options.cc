#include "common/synthesis/synthesis_options.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace rtdiff {

absl::StatusOr<RewardSource> ParseRewardSource(const std::string& name) {
  for (const RewardSource source : {RewardSource::kModel, RewardSource::kEnv}) {
    if (name == RewardSourceName(source)) return source;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown reward source '", name, "'; valid: model, env"));
}

const char* RewardSourceName(RewardSource source) {
  return source == RewardSource::kEnv ? "env" : "model";
}

namespace {

// Checks each row's minimum; keeps the first failure.
struct MinimumCheck {
  std::optional<InvalidSynthesisOption> first;

  template <typename T>
  void operator()(const NumberOption<T>& row, T value) {
    if (first.has_value()) return;
    const bool ok = (row.min_exclusive ? value > row.min : value >= row.min) ||
                    (row.zero_is_default && value == 0);
    if (ok) return;  // NaN fails both comparisons, so it is refused
    first = InvalidSynthesisOption{
        row.name, row.flag,
        absl::StrCat("must be ", row.min_exclusive ? "> " : ">= ", row.min,
                     row.zero_is_default ? " (or 0 for the checkpoint's default)" : "", ", got ",
                     value)};
  }
  void operator()(const SwitchOption&, bool) {}
  void operator()(const RewardSourceOption&, RewardSource) {}
};

// Appends each `changes_output` row as name=value; doubles in hex, so equal means bit-equal.
struct KeyWriter {
  std::string key;

  void operator()(const NumberOption<int64_t>& row, int64_t v) {
    Add(row.changes_output, row.name, absl::StrCat(v));
  }
  void operator()(const NumberOption<double>& row, double v) {
    Add(row.changes_output, row.name, absl::StrFormat("%a", v));
  }
  void operator()(const SwitchOption& row, bool v) {
    Add(row.changes_output, row.name, v ? "1" : "0");
  }
  void operator()(const RewardSourceOption& row, RewardSource v) {
    Add(row.changes_output, row.name, RewardSourceName(v));
  }
  void Add(bool changes_output, const char* name, const std::string& value) {
    if (changes_output) absl::StrAppend(&key, name, "=", value, ";");
  }
};

}  // namespace

std::optional<InvalidSynthesisOption> FindInvalidSynthesisOption(const SynthesisOptions& options) {
  MinimumCheck check;
  VisitSynthesisOptions(options, check);
  return check.first;
}

absl::Status ValidateSynthesisOptions(const SynthesisOptions& options) {
  const std::optional<InvalidSynthesisOption> invalid = FindInvalidSynthesisOption(options);
  if (!invalid.has_value()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(invalid->name, " ", invalid->problem));
}

std::string SynthesisOptionsKey(const SynthesisOptions& options) {
  KeyWriter writer;
  VisitSynthesisOptions(options, writer);
  return writer.key;
}

absl::Status ValidateJobLimits(const SynthesisOptions& o) {
  if (absl::Status s = ValidateSynthesisOptions(o); !s.ok()) return s;
  // Both are >= 1 (validated above); the division keeps the product from wrapping.
  if (o.states_per_job > kMaxWindowsPerJob / o.noises_per_state) {
    return absl::InvalidArgumentError(
        absl::StrCat("states_per_job · noises_per_state must be <= ", kMaxWindowsPerJob, ", got ",
                     o.states_per_job, " · ", o.noises_per_state));
  }
  if (o.sampling_steps > kSamplingStepsOption.max) {
    return absl::InvalidArgumentError(absl::StrCat(kSamplingStepsOption.name,
                                                   " must be <= ", kSamplingStepsOption.max,
                                                   ", got ", o.sampling_steps));
  }
  return absl::OkStatus();
}

absl::Status OodDetectorMissingError(const std::string& subject) {
  return absl::FailedPreconditionError(
      absl::StrCat(subject,
                   " has no OOD detector (ood_detector.bin), but option `ood_truncation` "
                   "is on: retrain with a detector, or turn `ood_truncation` off"));
}

}  // namespace rtdiff
