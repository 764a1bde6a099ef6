// SynthesisOptions: what a synthesis request may set (docs/algorithm.md §5, §6), validated once.
// Plain data with no engine in it, so the service validates requests without linking the engine.
//
// Thread-safety: plain data and pure functions.
#ifndef RTDIFF_COMMON_SYNTHESIS_SYNTHESIS_OPTIONS_H_
#define RTDIFF_COMMON_SYNTHESIS_SYNTHESIS_OPTIONS_H_

#include <cstdint>
#include <limits>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rtdiff {

// Where a synthetic transition's reward comes from.
enum class RewardSource {
  kModel,  // the reward channel the model generated (the paper's way)
  kEnv,    // the environment's reward function for s, as the dataset's rows are labelled
};
// "model", "env"; anything else is INVALID_ARGUMENT listing those.
[[nodiscard]] absl::StatusOr<RewardSource> ParseRewardSource(const std::string& name);
const char* RewardSourceName(RewardSource source);  // "model", "env"

// Limits that keep one job within what a worker can hold and one result within a few messages;
// the service checks them where options arrive from the wire (the coordinator's admission, the
// worker's job decoding).
inline constexpr int64_t kMaxWindowsPerJob = 16384;  // states_per_job · noises_per_state
inline constexpr int64_t kMaxSamplingSteps = 10000;

// The options table: one row per option, the one place where its name, flag, help, default and
// range are written. Its name is the SynthesisOptions field, the proto field of
// rtdiff.v1.SynthesisOptions (common/rpc/wire_format.cc converts by that name) and the Python
// client's keyword (it reads the proto's fields); the command line adds every row as a flag
// (client/cli/synthesis_flags.h); `changes_output` rows make the worker's synthesizer cache key.
// An option is added here, in SynthesisOptions, in the proto and where it is used.
template <typename T>
struct NumberOption {
  const char* name;
  const char* flag;
  const char* help;
  T default_value;
  T min = std::numeric_limits<T>::lowest();  // valid: >= min, or > min when min_exclusive
  bool min_exclusive = false;
  bool zero_is_default = false;           // 0 is valid too, and means "the checkpoint's default"
  T max = std::numeric_limits<T>::max();  // the service's limit (ValidateJobLimits) only
  bool changes_output = true;             // in the worker's synthesizer cache key

  constexpr NumberOption AtLeast(T m) const { return With(&NumberOption::min, m); }
  constexpr NumberOption Above(T m) const {
    return With(&NumberOption::min, m).With(&NumberOption::min_exclusive, true);
  }
  constexpr NumberOption OrZeroForDefault() const {
    return With(&NumberOption::zero_is_default, true);
  }
  constexpr NumberOption AtMostOnTheService(T m) const { return With(&NumberOption::max, m); }

 private:
  template <typename F>
  constexpr NumberOption With(F NumberOption::*field, F value) const {
    NumberOption copy = *this;
    copy.*field = value;
    return copy;
  }
};
struct SwitchOption {  // a bool; its flag sets it to the opposite of its default
  const char* name;
  const char* flag;
  const char* help;
  bool default_value;
  bool changes_output = true;
};
struct RewardSourceOption {  // a choice among ParseRewardSource's names
  const char* name;
  const char* flag;
  const char* help;
  RewardSource default_value;
  bool changes_output = true;
};

inline constexpr auto kSamplingStepsOption =
    NumberOption<int64_t>{"sampling_steps", "--steps",
                          "Heun steps (default: the checkpoint's, 128)", 0}
        .AtLeast(1)
        .OrZeroForDefault()
        .AtMostOnTheService(kMaxSamplingSteps);
inline constexpr SwitchOption kOodTruncationOption{
    "ood_truncation", "--no-ood", "Do not cut trajectories where they leave the data", true};
inline constexpr auto kDisMOption =
    NumberOption<double>{"dis_m", "--dis-m", "OOD cut threshold on d(s)", 1.5}.Above(0.0);
inline constexpr SwitchOption kNoiseControlOption{"noise_control", "--no-noise-control",
                                                  "Use i.i.d. initial noises", true};
inline constexpr auto kNoisesPerStateOption =
    NumberOption<int64_t>{"noises_per_state", "--noises-per-state", "Noises per initial state (n)",
                          8}
        .AtLeast(1);
inline constexpr auto kStatesPerJobOption =
    NumberOption<int64_t>{"states_per_job", "--states-per-job", "Initial states per job (K)", 32}
        .AtLeast(1);
inline constexpr RewardSourceOption kRewardsOption{
    "rewards", "--rewards",
    "Rewards of the synthetic transitions: model (generated, the paper's way) | env (the "
    "environment's reward of each transition's s, as the dataset labels it)",
    RewardSource::kModel};

struct SynthesisOptions {
  int64_t sampling_steps = kSamplingStepsOption.default_value;     // Heun steps; 0 = default
  bool ood_truncation = kOodTruncationOption.default_value;        // cut where they leave
  double dis_m = kDisMOption.default_value;                        // the cut threshold on d(s)
  bool noise_control = kNoiseControlOption.default_value;          // spread the n noises apart
  int64_t noises_per_state = kNoisesPerStateOption.default_value;  // n
  int64_t states_per_job = kStatesPerJobOption.default_value;      // K: K·n windows per job
  RewardSource rewards = kRewardsOption.default_value;
};

// Calls visit(row, field) for every row of the table with its field of `options`, in the order
// above. `Options` is SynthesisOptions or const SynthesisOptions.
template <typename Options, typename Visit>
void VisitSynthesisOptions(Options& options, Visit&& visit) {
  visit(kSamplingStepsOption, options.sampling_steps);
  visit(kOodTruncationOption, options.ood_truncation);
  visit(kDisMOption, options.dis_m);
  visit(kNoiseControlOption, options.noise_control);
  visit(kNoisesPerStateOption, options.noises_per_state);
  visit(kStatesPerJobOption, options.states_per_job);
  visit(kRewardsOption, options.rewards);
}

// The first option below its row's minimum: its name, its flag, and what is wrong with it
// ("must be > 0, got 0"). Every boundary reports it the same way: ValidateSynthesisOptions as
// "<name> <problem>", the command line as "<flag>: <problem>".
struct InvalidSynthesisOption {
  const char* name;
  const char* flag;
  std::string problem;
};
std::optional<InvalidSynthesisOption> FindInvalidSynthesisOption(const SynthesisOptions& options);

// INVALID_ARGUMENT naming the field when an option is out of range.
[[nodiscard]] absl::Status ValidateSynthesisOptions(const SynthesisOptions& options);

// A string equal for two options exactly when every `changes_output` option is equal (doubles
// compared bit for bit): the worker's key for the synthesizers it keeps.
std::string SynthesisOptionsKey(const SynthesisOptions& options);

// ValidateSynthesisOptions, then the two limits above; INVALID_ARGUMENT naming the field.
[[nodiscard]] absl::Status ValidateJobLimits(const SynthesisOptions& options);

// FAILED_PRECONDITION: `subject` (a checkpoint, a model) has no OOD detector but the options ask
// for OOD truncation. The one message every layer returns, naming the file and the option.
[[nodiscard]] absl::Status OodDetectorMissingError(const std::string& subject);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_SYNTHESIS_SYNTHESIS_OPTIONS_H_
