#include "common/synthesis/synthesis_options.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>

namespace rtdiff {
namespace {

TEST(JobInitialStateRowTest, IsJobTimesKPlusIModRows) {
  for (int64_t rows : {1, 2, 7, 64}) {
    for (int64_t k : {1, 3, 32}) {
      for (int64_t job = 0; job < 20; ++job) {
        for (int64_t i = 0; i < k; ++i) {
          EXPECT_EQ(JobInitialStateRow(job, k, i, rows), (job * k + i) % rows)
              << "job " << job << " k " << k << " i " << i << " rows " << rows;
        }
      }
    }
  }
}

TEST(JobInitialStateRowTest, DoesNotOverflowForHugeJobIndices) {
  // job·K would overflow int64 here; the row must still be (job·K + i) mod rows, computed in
  // exact (128-bit) arithmetic.
  const int64_t job = std::numeric_limits<int64_t>::max();
  const int64_t rows = 7, k = 1 << 20;
  const int64_t expected = static_cast<int64_t>(((static_cast<__int128>(job) * k) + 5) % rows);
  const int64_t row = JobInitialStateRow(job, k, 5, rows);
  EXPECT_EQ(row, expected);
  EXPECT_GE(row, 0);
  EXPECT_LT(row, rows);
}

TEST(SynthesisOptionsTest, OutOfRangeOptionsAreRefusedNamingTheField) {
  SynthesisOptions o;
  EXPECT_TRUE(ValidateSynthesisOptions(o).ok());
  o.states_per_job = 0;
  const absl::Status status = ValidateSynthesisOptions(o);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("states_per_job"), std::string::npos) << status;
}

}  // namespace
}  // namespace rtdiff
