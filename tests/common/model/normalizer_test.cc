#include "common/model/normalizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "common/base/rng.h"

namespace rtdiff {
namespace {

// One 200-step episode of a 2-D point drifting by small steps; rewards 0/1.
Dataset DriftDataset() {
  Dataset d;
  const int64_t n = 200;
  d.observations = FloatMatrix(n, 2);
  d.actions = FloatMatrix(n, 1);
  d.next_observations = FloatMatrix(n, 2);
  Rng rng(3);
  float x = 0, y = 1;
  for (int64_t t = 0; t < n; ++t) {
    d.observations.row(t)[0] = x;
    d.observations.row(t)[1] = y;
    d.actions.row(t)[0] = static_cast<float>(rng.Normal());
    x += 0.01f + 0.002f * d.actions.row(t)[0];
    y -= 0.02f;
    d.next_observations.row(t)[0] = x;
    d.next_observations.row(t)[1] = y;
    d.rewards.push_back(t % 10 == 0 ? 1.0f : 0.0f);
    d.terminals.push_back(0);
    d.timeouts.push_back(t + 1 == n ? 1 : 0);
  }
  return d;
}

TEST(NormalizerTest, EncodedWindowsAreStandardisedAndDecodeBackWithColumnZeroExact) {
  const Dataset d = DriftDataset();
  for (Direction direction : {Direction::kReverse, Direction::kForward}) {
    auto windows = TrajectoryWindows::Create(d, direction, 8);
    ASSERT_TRUE(windows.ok()) << windows.status();
    auto normalizer = Normalizer::Fit(d, *windows, WindowEncoding{});
    ASSERT_TRUE(normalizer.ok()) << normalizer.status();
    const WindowLayout& layout = windows->layout();
    const int64_t dim = layout.sample_dim(), rows = windows->size();
    std::vector<float> raw(static_cast<size_t>(rows * dim)), cond(static_cast<size_t>(rows * 2));
    for (int64_t i = 0; i < rows; ++i) {
      windows->Fill(i, raw.data() + i * dim, cond.data() + i * layout.cond_dim());
    }
    std::vector<float> x = raw;
    normalizer->EncodeSamples(x.data(), rows);
    // Column 1's state dims are increments: standardised, their mean ~0 and std ~1 over the
    // windows (the steps are constant but for the action noise in x).
    double sum = 0, sum2 = 0;
    const int64_t c1 = layout.column_width();
    for (int64_t i = 0; i < rows; ++i) {
      const double v = x[static_cast<size_t>(i * dim + c1)];
      sum += v;
      sum2 += v * v;
    }
    const double mean = sum / rows, var = sum2 / rows - mean * mean;
    EXPECT_NEAR(mean, 0.0, 0.05);
    EXPECT_NEAR(var, 1.0, 0.1);
    // Decoding rebuilds the raw windows; with column 0's states given, those come out exactly.
    std::vector<float> s0(static_cast<size_t>(rows * 2));
    for (int64_t i = 0; i < rows; ++i) {
      s0[static_cast<size_t>(2 * i)] = raw[static_cast<size_t>(i * dim)];
      s0[static_cast<size_t>(2 * i + 1)] = raw[static_cast<size_t>(i * dim + 1)];
    }
    normalizer->DecodeSamples(x.data(), rows, s0.data());
    for (int64_t i = 0; i < rows; ++i) {
      EXPECT_EQ(x[static_cast<size_t>(i * dim)], raw[static_cast<size_t>(i * dim)]);
      EXPECT_EQ(x[static_cast<size_t>(i * dim + 1)], raw[static_cast<size_t>(i * dim + 1)]);
      for (int64_t j = 0; j < dim; ++j) {
        EXPECT_NEAR(x[static_cast<size_t>(i * dim + j)], raw[static_cast<size_t>(i * dim + j)],
                    1e-4)
            << "window " << i << " value " << j;
      }
    }
  }
}

TEST(NormalizerTest, StoredStatisticsThatDisagreeWithTheLayoutAreRefusedNamingTheField) {
  const Dataset d = DriftDataset();
  auto windows = TrajectoryWindows::Create(d, Direction::kReverse, 8);
  ASSERT_TRUE(windows.ok());
  auto fitted = Normalizer::Fit(d, *windows, WindowEncoding{});
  ASSERT_TRUE(fitted.ok());
  const NormalizerStats good = fitted->stats();
  EXPECT_TRUE(Normalizer::FromStats(good, windows->layout(), WindowEncoding{}).ok());

  NormalizerStats short_mean = good;
  short_mean.obs_mean.pop_back();
  absl::StatusOr<Normalizer> bad =
      Normalizer::FromStats(short_mean, windows->layout(), WindowEncoding{});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("obs_mean"), std::string::npos) << bad.status();

  NormalizerStats nan_std = good;
  nan_std.delta_std[0] = std::nanf("");
  bad = Normalizer::FromStats(nan_std, windows->layout(), WindowEncoding{});
  EXPECT_NE(bad.status().message().find("delta_std"), std::string::npos) << bad.status();

  // Absolute states carry no increment statistics.
  bad = Normalizer::FromStats(good, windows->layout(), kLegacyWindowEncoding);
  EXPECT_NE(bad.status().message().find("delta_"), std::string::npos) << bad.status();
}

}  // namespace
}  // namespace rtdiff
