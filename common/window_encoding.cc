#include "common/window_encoding.h"

#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

// The offsets of the states in a sample, column 0 first: every column for trajectory windows,
// s and s' for a transition row.
std::vector<int64_t> StateOffsets(const WindowLayout& layout) {
  if (layout.direction == Direction::kTransition) return {0, layout.column_width()};
  std::vector<int64_t> offsets;
  for (int64_t c = 0; c < layout.num_columns(); ++c) offsets.push_back(c * layout.column_width());
  return offsets;
}

}  // namespace

absl::StatusOr<StateEncoding> ParseStateEncoding(const std::string& name) {
  if (name == "absolute") return StateEncoding::kAbsolute;
  if (name == "increments") return StateEncoding::kIncrements;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown state encoding '", name, "'; valid: absolute, increments"));
}

std::string StateEncodingName(StateEncoding encoding) {
  return encoding == StateEncoding::kAbsolute ? "absolute" : "increments";
}

absl::Status ValidateWindowEncoding(const WindowEncoding& encoding) {
  if (!(encoding.reward_weight > 0 && encoding.reward_weight <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("reward_weight must be in (0, 1], got ", encoding.reward_weight));
  }
  return absl::OkStatus();
}

void StatesToIncrements(const WindowLayout& layout, float* sample) {
  const std::vector<int64_t> at = StateOffsets(layout);
  // Last column first, so every difference reads its neighbour before that one is replaced.
  for (size_t c = at.size() - 1; c >= 1; --c) {
    for (int64_t k = 0; k < layout.obs_dim; ++k) {
      sample[at[c] + k] = static_cast<float>(static_cast<double>(sample[at[c] + k]) -
                                             static_cast<double>(sample[at[c - 1] + k]));
    }
  }
}

void IncrementsToStates(const WindowLayout& layout, float* sample) {
  const std::vector<int64_t> at = StateOffsets(layout);
  std::vector<double> state(sample, sample + layout.obs_dim);  // column 0
  for (size_t c = 1; c < at.size(); ++c) {
    for (int64_t k = 0; k < layout.obs_dim; ++k) {
      state[k] += sample[at[c] + k];
      sample[at[c] + k] = static_cast<float>(state[k]);
    }
  }
}

}  // namespace rtdiff
