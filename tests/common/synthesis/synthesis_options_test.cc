#include "common/synthesis/synthesis_options.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

TEST(SynthesisOptionsTest, JobLimitsBoundWindowsAndStepsWithoutOverflow) {
  SynthesisOptions o;
  EXPECT_TRUE(ValidateJobLimits(o).ok());
  o.states_per_job = kMaxWindowsPerJob;
  o.noises_per_state = 1;
  EXPECT_TRUE(ValidateJobLimits(o).ok());
  for (const auto& [k, n] : {std::pair<int64_t, int64_t>{kMaxWindowsPerJob + 1, 1},
                             {std::numeric_limits<int64_t>::max(), 2},
                             {int64_t{1} << 32, int64_t{1} << 32}}) {
    o.states_per_job = k;
    o.noises_per_state = n;
    const absl::Status status = ValidateJobLimits(o);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << k << " " << n;
    EXPECT_NE(status.message().find("states_per_job · noises_per_state"), std::string::npos)
        << status;
  }
  o = SynthesisOptions();
  o.sampling_steps = kMaxSamplingSteps + 1;
  EXPECT_NE(ValidateJobLimits(o).message().find("sampling_steps"), std::string::npos);
}

TEST(SynthesisOptionsTest, OutOfRangeOptionsAreRefusedNamingTheField) {
  SynthesisOptions o;
  EXPECT_TRUE(ValidateSynthesisOptions(o).ok());
  o.states_per_job = 0;
  const absl::Status status = ValidateSynthesisOptions(o);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("states_per_job"), std::string::npos) << status;
}

// For each number row: the smallest valid value passes, the next value down fails with the
// row's name, its flag and "must be"; 0 passes where it means the checkpoint's default.
TEST(SynthesisOptionsTableTest, EveryNumberRowRefusesJustBelowItsMinimumNamingNameAndFlag) {
  int rows = 0;
  SynthesisOptions probe;
  VisitSynthesisOptions(probe, [&](const auto& row, auto& field) {
    using Row = std::decay_t<decltype(row)>;
    if constexpr (std::is_same_v<Row, NumberOption<int64_t>> ||
                  std::is_same_v<Row, NumberOption<double>>) {
      ++rows;
      SCOPED_TRACE(row.name);
      const auto saved = field;
      using T = std::decay_t<decltype(field)>;
      T low_valid = row.min, invalid = row.min;
      if constexpr (std::is_floating_point_v<T>) {
        if (row.min_exclusive) low_valid = std::nextafter(row.min, std::numeric_limits<T>::max());
        if (!row.min_exclusive) invalid = std::nextafter(row.min, std::numeric_limits<T>::lowest());
      } else {
        if (row.min_exclusive) low_valid = row.min + 1;
        if (!row.min_exclusive) invalid = row.min - 1;
      }
      field = low_valid;
      EXPECT_TRUE(ValidateSynthesisOptions(probe).ok()) << low_valid;
      field = invalid;
      if (row.zero_is_default && invalid == 0) {  // 0 is valid here: one further down
        invalid = -1;
        field = -1;
      }
      const absl::Status status = ValidateSynthesisOptions(probe);
      EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << invalid;
      EXPECT_EQ(status.message().find(std::string(row.name) + " must be "), 0u) << status;
      const std::optional<InvalidSynthesisOption> found = FindInvalidSynthesisOption(probe);
      ASSERT_TRUE(found.has_value());
      EXPECT_STREQ(found->flag, row.flag);
      EXPECT_EQ(absl::StrCat(found->name, " ", found->problem), status.message());
      if (row.zero_is_default) {
        field = 0;
        EXPECT_TRUE(ValidateSynthesisOptions(probe).ok());
      }
      field = saved;
    }
  });
  EXPECT_EQ(rows, 4);
  SynthesisOptions nan;
  nan.dis_m = std::nan("");
  EXPECT_EQ(ValidateSynthesisOptions(nan).message(), "dis_m must be > 0, got nan");
}

// Each option changed on its own changes the key; equal options give equal keys.
TEST(SynthesisOptionsTableTest, TheCacheKeyChangesWithEveryOptionThatChangesTheOutput) {
  const SynthesisOptions defaults;
  const std::string base = SynthesisOptionsKey(defaults);
  EXPECT_EQ(SynthesisOptionsKey(SynthesisOptions()), base);
  int changed = 0;
  for (int which = 0; which < 7; ++which) {
    SynthesisOptions o;
    int index = 0;
    bool changes_output = false;
    VisitSynthesisOptions(o, [&](const auto& row, auto& field) {
      if (index++ != which) return;
      changes_output = row.changes_output;
      using T = std::decay_t<decltype(field)>;
      if constexpr (std::is_same_v<T, bool>) {
        field = !field;
      } else if constexpr (std::is_same_v<T, RewardSource>) {
        field = field == RewardSource::kEnv ? RewardSource::kModel : RewardSource::kEnv;
      } else if constexpr (std::is_floating_point_v<T>) {
        field = std::nextafter(field, std::numeric_limits<T>::max());  // one ulp: still a change
      } else {
        field = field + 1;
      }
    });
    ASSERT_EQ(index, 7) << "the table has 7 rows; this test perturbs each";
    EXPECT_EQ(SynthesisOptionsKey(o) != base, changes_output) << "row " << which;
    changed += changes_output;
  }
  EXPECT_EQ(changed, 7);
}

}  // namespace
}  // namespace rtdiff
