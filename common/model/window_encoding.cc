#include "common/model/window_encoding.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

// The states of a sample, column 0 first: every column of a trajectory window, or s and s' of a
// transition row. No allocation: these run on every sample of every training step.
struct StateSlots {
  explicit StateSlots(const WindowLayout& layout)
      : count(layout.direction == Direction::kTransition ? 2 : layout.num_columns()),
        stride(layout.column_width()) {}
  int64_t offset(int64_t slot) const { return slot * stride; }
  int64_t count;
  int64_t stride;  // a transition's s' follows its (s, a, r) column, as a next column would
};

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
  const StateSlots slots(layout);
  for (int64_t k = 0; k < layout.obs_dim; ++k) {
    // Last slot first, so every difference reads its neighbour before that one is replaced.
    for (int64_t c = slots.count - 1; c >= 1; --c) {
      float& state = sample[slots.offset(c) + k];
      state = static_cast<float>(static_cast<double>(state) -
                                 static_cast<double>(sample[slots.offset(c - 1) + k]));
    }
  }
}

void IncrementsToStates(const WindowLayout& layout, float* sample) {
  const StateSlots slots(layout);
  for (int64_t k = 0; k < layout.obs_dim; ++k) {
    double state = sample[k];  // column 0
    for (int64_t c = 1; c < slots.count; ++c) {
      float& increment = sample[slots.offset(c) + k];
      state += increment;
      increment = static_cast<float>(state);
    }
  }
}

}  // namespace rtdiff
