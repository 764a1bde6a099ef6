#include "common/model/window_encoding.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "common/env/env_registry.h"
#include "common/env/maze2d_dataset_generator.h"
#include "common/model/normalizer.h"

namespace rtdiff {
namespace {

// Observation (t, t²/10) at row t, so increments differ from row to row.
Dataset QuadraticDataset(int64_t n) {
  Dataset d;
  d.observations = FloatMatrix(n, 2);
  d.actions = FloatMatrix(n, 1);
  d.rewards.assign(n, 0);
  d.terminals.assign(n, 0);
  d.timeouts.assign(n, 0);
  for (int64_t t = 0; t < n; ++t) {
    d.observations.at(t, 0) = static_cast<float>(t);
    d.observations.at(t, 1) = static_cast<float>(t * t) / 10.0f;
    d.actions.at(t, 0) = static_cast<float>(-t);
    d.rewards[t] = t % 7 == 0 ? 1.0f : 0.0f;
  }
  d.timeouts[n - 1] = 1;
  return d;
}

// A real Maze2D dataset: MuJoCo states with velocities that cross zero, positions of mixed
// exponents — the values whose float differences round.
const Dataset& MazeData() {
  static const Dataset* data = [] {
    Maze2dGeneratorOptions o;
    o.steps = 3000;
    o.seed = 3;
    o.action_noise = 0.5;
    return new Dataset(GenerateMaze2dDataset(*FindEnvSpec("maze2d-umaze"), o).value());
  }();
  return *data;
}

// The distance in units in the last place between two floats of the same sign region.
int64_t UlpDistance(float a, float b) {
  if (a == b) return 0;
  int32_t ia, ib;
  std::memcpy(&ia, &a, 4);
  std::memcpy(&ib, &b, 4);
  if (ia < 0) ia = std::numeric_limits<int32_t>::min() - ia;
  if (ib < 0) ib = std::numeric_limits<int32_t>::min() - ib;
  return std::abs(static_cast<int64_t>(ia) - static_cast<int64_t>(ib));
}

class WindowEncodingTest : public ::testing::Test {};

TEST_F(WindowEncodingTest, ParsesNamesAndValidatesTheRewardWeight) {
  EXPECT_EQ(*ParseStateEncoding("absolute"), StateEncoding::kAbsolute);
  EXPECT_EQ(*ParseStateEncoding("increments"), StateEncoding::kIncrements);
  auto bad = ParseStateEncoding("deltas");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("valid: absolute, increments"), std::string::npos);
  for (StateEncoding e : {StateEncoding::kAbsolute, StateEncoding::kIncrements}) {
    EXPECT_EQ(*ParseStateEncoding(StateEncodingName(e)), e);
  }
  EXPECT_TRUE(ValidateWindowEncoding({StateEncoding::kIncrements, 1.0}).ok());
  EXPECT_TRUE(ValidateWindowEncoding({StateEncoding::kIncrements, 0.05}).ok());
  for (double bad_weight : {0.0, -0.5, 1.5, std::nan("")}) {
    const absl::Status s = ValidateWindowEncoding({StateEncoding::kIncrements, bad_weight});
    ASSERT_FALSE(s.ok()) << bad_weight;
    EXPECT_NE(s.message().find("reward_weight"), absl::string_view::npos) << s;
  }
}

TEST_F(WindowEncodingTest, ColumnsAfterTheFirstHoldTheStepTowardColumnZero) {
  const Dataset d = QuadraticDataset(10);
  auto reverse = TrajectoryWindows::Create(d, Direction::kReverse, 3);
  ASSERT_TRUE(reverse.ok());
  std::vector<float> x(static_cast<size_t>(reverse->layout().sample_dim())), cond(2);
  reverse->Fill(0, x.data(), cond.data());  // column i = row 3 − i
  StatesToIncrements(reverse->layout(), x.data());
  const int64_t w = reverse->layout().column_width();
  EXPECT_EQ(x[0], 3.0f);  // column 0 keeps s0
  EXPECT_EQ(x[1], 0.9f);
  for (int i = 1; i <= 3; ++i) {
    const float row = 3 - i;
    EXPECT_EQ(x[i * w], -1.0f) << i;  // s_{−i} − s_{−i+1}
    EXPECT_FLOAT_EQ(x[i * w + 1], (row * row - (row + 1) * (row + 1)) / 10.0f) << i;
    EXPECT_EQ(x[i * w + 2], -row) << "actions are untouched";
  }

  auto forward = TrajectoryWindows::Create(d, Direction::kForward, 2);
  ASSERT_TRUE(forward.ok());
  forward->Fill(4, x.data(), cond.data());  // rows 4, 5, 6
  StatesToIncrements(forward->layout(), x.data());
  EXPECT_EQ(x[0], 4.0f);
  EXPECT_EQ(x[w], 1.0f);
  EXPECT_FLOAT_EQ(x[w + 1], (25.0f - 16.0f) / 10.0f);

  auto transition = TrajectoryWindows::Create(d, Direction::kTransition, 0);
  ASSERT_TRUE(transition.ok());
  std::vector<float> row(static_cast<size_t>(transition->layout().sample_dim()));
  transition->Fill(2, row.data(), nullptr);  // row 2 → row 3
  StatesToIncrements(transition->layout(), row.data());
  EXPECT_EQ(row[0], 2.0f);
  EXPECT_EQ(row[w], 1.0f);  // s' − s
  EXPECT_FLOAT_EQ(row[w + 1], 0.5f);
  EXPECT_EQ(row[w + 2], 0.0f) << "the terminal flag is untouched";
}

TEST_F(WindowEncodingTest, IncrementWindowsRoundTripForEveryDirection) {
  // Window → increments → window, on real MuJoCo states. Column 0 (the in-painted s0) and every
  // action and reward come back bit for bit. A rebuilt state differs from the original only where
  // a float increment s_i − s_{i−1} itself rounded (bit-exactness is impossible in general: when
  // s_{i−1} = 0.3 and s_i = 1e-4 no float Δ has s_{i−1} + Δ = s_i), so the error of column i is
  // bounded by the rounding of the i increments behind it (each |Δ| ≤ 2·max|s|) and of the sum:
  // (2i + 1) · 2⁻²⁴ · max_j≤i |s_j| per dimension.
  // Measured: 93% of the rebuilt values of trajectory windows and 98% of transition rows come back
  // bit for bit.
  for (auto [direction, horizon] :
       {std::pair{Direction::kReverse, int64_t{32}}, std::pair{Direction::kForward, int64_t{32}},
        std::pair{Direction::kTransition, int64_t{0}}}) {
    SCOPED_TRACE(DirectionName(direction));
    auto windows = TrajectoryWindows::Create(MazeData(), direction, horizon);
    ASSERT_TRUE(windows.ok()) << windows.status();
    const WindowLayout& layout = windows->layout();
    std::vector<float> raw(static_cast<size_t>(layout.sample_dim())), x(raw.size()), cond(4);
    const int64_t width = layout.column_width();
    const std::vector<int64_t> state_at =
        direction == Direction::kTransition ? std::vector<int64_t>{0, width} : [&] {
          std::vector<int64_t> at;
          for (int64_t c = 0; c <= horizon; ++c) at.push_back(c * width);
          return at;
        }();
    int64_t values = 0, inexact = 0;
    for (int64_t i = 0; i < windows->size(); i += 7) {
      windows->Fill(i, raw.data(), cond.data());
      x = raw;
      StatesToIncrements(layout, x.data());
      IncrementsToStates(layout, x.data());
      for (size_t k = 0; k < raw.size(); ++k) {
        const bool is_state = std::any_of(state_at.begin(), state_at.end(), [&](int64_t at) {
          return static_cast<int64_t>(k) >= at && static_cast<int64_t>(k) < at + 4;
        });
        if (!is_state || static_cast<int64_t>(k) < 4) {
          ASSERT_EQ(UlpDistance(x[k], raw[k]), 0) << "s0, actions and rewards must be exact: " << k;
          continue;
        }
        const int64_t column = static_cast<int64_t>(
            std::find_if(state_at.rbegin(), state_at.rend(),
                         [&](int64_t at) { return static_cast<int64_t>(k) >= at; }) -
            state_at.rbegin());
        const int64_t c = static_cast<int64_t>(state_at.size()) - 1 - column;
        const int64_t dim = static_cast<int64_t>(k) - state_at[c];
        double largest = 0;
        for (int64_t j = 0; j <= c; ++j)
          largest = std::max(largest, static_cast<double>(std::abs(raw[state_at[j] + dim])));
        ASSERT_LE(std::abs(static_cast<double>(x[k]) - raw[k]),
                  (2 * c + 1) * std::ldexp(largest, -24))
            << "column " << c << " dim " << dim;
        inexact += x[k] != raw[k];
        ++values;
      }
    }
    std::printf("%s: %lld of %lld rebuilt state values not bit-exact\n",
                DirectionName(direction).c_str(), static_cast<long long>(inexact),
                static_cast<long long>(values));
    EXPECT_LT(inexact, values / 10);
  }
}

TEST_F(WindowEncodingTest, NormalizerFitsIncrementStatisticsInTheWindowsDirection) {
  const Dataset d = QuadraticDataset(50);
  for (Direction direction : {Direction::kReverse, Direction::kForward}) {
    auto w = TrajectoryWindows::Create(d, direction, 4);
    ASSERT_TRUE(w.ok());
    auto n = Normalizer::Fit(d, *w, WindowEncoding{});
    ASSERT_TRUE(n.ok()) << n.status();
    ASSERT_EQ(n->stats().delta_mean.size(), 2u);
    // Dimension 0 moves by +1 per step forward, −1 per step back, with no spread.
    EXPECT_FLOAT_EQ(n->stats().delta_mean[0], direction == Direction::kReverse ? -1.0f : 1.0f);
    EXPECT_NEAR(n->stats().delta_std[0], 0.0f, 1e-6);
    EXPECT_GT(n->stats().delta_std[1], 1.0f);  // (2t+1)/10 spreads
  }
  auto absolute = TrajectoryWindows::Create(d, Direction::kReverse, 4);
  auto n = Normalizer::Fit(d, *absolute, kLegacyWindowEncoding);
  ASSERT_TRUE(n.ok());
  EXPECT_TRUE(n->stats().delta_mean.empty());
  EXPECT_FALSE(Normalizer::Fit(d, *absolute, {StateEncoding::kIncrements, 2.0}).ok());
}

TEST_F(WindowEncodingTest, EncodeDecodeRoundTripsWithExactColumnZeroAndWeightedReward) {
  auto w = TrajectoryWindows::Create(MazeData(), Direction::kReverse, 32);
  ASSERT_TRUE(w.ok());
  const WindowLayout& layout = w->layout();
  auto n = Normalizer::Fit(MazeData(), *w, {StateEncoding::kIncrements, 0.25});
  ASSERT_TRUE(n.ok()) << n.status();
  const int64_t width = layout.column_width();
  std::vector<float> raw(static_cast<size_t>(layout.sample_dim())), x(raw.size()), cond(4);
  w->Fill(100, raw.data(), cond.data());
  x = raw;
  n->EncodeSamples(x.data(), 1);
  // Column 1's x is an increment: (Δx − delta_mean) / (delta_std + ε).
  const float dx = raw[width] - raw[0];
  EXPECT_NEAR(x[width], (dx - n->stats().delta_mean[0]) / (n->stats().delta_std[0] + 1e-5f), 1e-4);
  // The reward channel has std 0.25: (r − mean) / ((std + ε) / 0.25).
  const int64_t r = 4 + 2;
  EXPECT_NEAR(x[r], (raw[r] - n->stats().reward_mean) * 0.25f / (n->stats().reward_std + 1e-5f),
              1e-5);
  n->DecodeSamples(x.data(), 1, cond.data());
  for (int k = 0; k < 4; ++k) EXPECT_EQ(x[k], cond[k]) << "s0 must come out bit for bit";
  for (size_t k = 4; k < raw.size(); ++k) {
    EXPECT_NEAR(x[k], raw[k], 1e-4 * (1 + std::abs(raw[k]))) << k;
  }
}

}  // namespace
}  // namespace rtdiff
