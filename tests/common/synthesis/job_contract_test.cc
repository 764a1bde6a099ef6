#include "common/synthesis/job_contract.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <set>
#include <tuple>
#include <vector>

#include "common/base/rng.h"

namespace rtdiff {
namespace {

TEST(JobInitialStateRowTest, IsJobTimesKPlusIModRows) {
  for (int64_t rows : {1, 2, 7, 64}) {
    for (int64_t k : {1, 3, 32}) {
      for (int64_t job = 0; job < 20; ++job) {
        for (int64_t i = 0; i < k; ++i) {
          EXPECT_EQ(*JobInitialStateRow(job, k, i, rows), (job * k + i) % rows)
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
  const absl::StatusOr<int64_t> row = JobInitialStateRow(job, k, 5, rows);
  ASSERT_TRUE(row.ok()) << row.status();
  EXPECT_EQ(*row, expected);
  EXPECT_GE(*row, 0);
  EXPECT_LT(*row, rows);
}

TEST(JobInitialStateRowTest, RefusesNegativeIndicesAndEmptyArrays) {
  // A job index that wrapped (-2^63) would select a row before the values array: refused, as is
  // every other argument outside its range, naming the arguments.
  constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
  for (const auto& [job, k, i, rows] :
       {std::tuple<int64_t, int64_t, int64_t, int64_t>{kMin, 32, 0, 1000000},
        {-1, 32, 0, 10},
        {0, 32, -1, 10},
        {0, 0, 0, 10},
        {0, 32, 0, 0},
        {0, 32, 0, kMin}}) {
    const absl::StatusOr<int64_t> row = JobInitialStateRow(job, k, i, rows);
    EXPECT_EQ(row.status().code(), absl::StatusCode::kInvalidArgument)
        << "job " << job << " k " << k << " i " << i << " rows " << rows;
    EXPECT_NE(row.status().message().find("job_index >= 0"), std::string::npos) << row.status();
  }
}

TEST(JobContractTest, JobSeedsAndPoolRowsAreFixedByTheRequestSeedAndTheJobIndex) {
  EXPECT_EQ(JobSeed(11, 1), MixSeed(11, 1));
  EXPECT_NE(JobSeed(11, 1), JobSeed(11, 2));
  EXPECT_NE(JobSeed(11, 1), JobSeed(12, 1));
  const std::vector<int64_t> rows = PoolStateRows(JobSeed(11, 1), 32, 7);
  EXPECT_EQ(rows, PoolStateRows(JobSeed(11, 1), 32, 7));
  EXPECT_NE(rows, PoolStateRows(JobSeed(11, 2), 32, 7));
  ASSERT_EQ(rows.size(), 32u);
  std::set<int64_t> seen(rows.begin(), rows.end());
  EXPECT_GT(seen.size(), 3u);  // 32 uniform draws over 7 rows reach most of them
  for (int64_t r : rows) {
    EXPECT_GE(r, 0);
    EXPECT_LT(r, 7);
  }
}

TEST(JobContractTest, RowsKeptStopsExactlyAtN) {
  EXPECT_EQ(RowsKept(10, 0, 25), 10);
  EXPECT_EQ(RowsKept(10, 20, 25), 5);
  EXPECT_EQ(RowsKept(10, 15, 25), 10);
  EXPECT_EQ(RowsKept(0, 20, 25), 0);
  EXPECT_EQ(RowsKept(10, 25, 25), 0);
}

TEST(JobContractTest, TheBarrenJobsErrorIsFailedPreconditionNamingTheCountAndDisM) {
  const absl::Status s = BarrenJobsError(kMaxBarrenJobs);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.message().find("100 consecutive jobs produced no transition"), 0u) << s;
  EXPECT_NE(s.message().find("dis_m"), std::string::npos) << s;
}

// A result of two trajectories (lengths 2 and 1) of job 3 of seed 9, K = 2, n = 2, L = 2.
TransitionBatch ValidResult() {
  TransitionBatch b = TransitionBatch::Sized(2, 1, 3);
  for (int64_t i = 0; i < 2; ++i) {
    TrajectoryRecord t;
    t.job = 3;
    t.job_seed = JobSeed(9, 3);
    t.state_index = i;
    t.noise_index = 1;
    t.first_transition = i == 0 ? 0 : 2;
    t.length = i == 0 ? 2 : 1;
    t.cut_distance = i == 0 ? -1.0f : 2.5f;
    b.trajectories.push_back(t);
  }
  return b;
}

TEST(JobContractTest, ResultChecksAcceptWhatAJobCanProduceAndNameWhatItCannot) {
  const JobShape shape{2, 2, 2};
  EXPECT_EQ(shape.max_trajectories(), 4);
  EXPECT_EQ(shape.max_transitions(), 8);
  const TransitionBatch good = ValidResult();
  EXPECT_TRUE(CheckJobResultBounds(good, shape).ok());
  EXPECT_TRUE(CheckJobResultValues(good, 0).ok());
  EXPECT_TRUE(CheckJobTrajectories(good, shape, 9, 3).ok());

  EXPECT_NE(CheckJobTrajectories(good, shape, 9, 4).message().find("expected job 4"),
            std::string::npos);
  EXPECT_NE(CheckJobTrajectories(good, shape, 8, 3).message().find("seed"), std::string::npos);
  EXPECT_NE(CheckJobTrajectories(good, JobShape{1, 2, 2}, 9, 3).message().find("state_index"),
            std::string::npos);
  EXPECT_NE(CheckJobTrajectories(good, JobShape{2, 2, 1}, 9, 3).message().find("length"),
            std::string::npos);
  TransitionBatch gap = good;
  gap.trajectories[1].first_transition = 1;
  EXPECT_NE(CheckJobTrajectories(gap, shape, 9, 3).message().find("expected it to start at 2"),
            std::string::npos);
  TransitionBatch cut = good;
  cut.trajectories[1].cut_distance = -0.5f;
  EXPECT_NE(CheckJobTrajectories(cut, shape, 9, 3).message().find("cut_distance"),
            std::string::npos);
  EXPECT_NE(CheckJobResultBounds(good, JobShape{1, 1, 2}).message().find("at most 2"),
            std::string::npos);
  TransitionBatch nan = good;
  nan.rewards[2] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(CheckJobResultValues(nan, 3).ok());  // only rows from 3 on are new
  EXPECT_NE(CheckJobResultValues(nan, 0).message().find("reward of transition 2"),
            std::string::npos);
}

}  // namespace
}  // namespace rtdiff
