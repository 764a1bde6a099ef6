// Replay: the exact synthetic share per batch, D4RL's qlearning_dataset rows, CORL's state
// normalisation, and the errors for transitions that do not fit the store.
#include "client/rl/replay_buffer.h"

#include <gtest/gtest.h>

#include <thread>

namespace rtdiff {
namespace {

// `n` transitions in 2-D with every reward equal to `reward` (a tag for where a row came from).
TransitionBatch Tagged(int64_t n, float reward) {
  TransitionBatch t;
  t.observations = FloatMatrix(n, 2);
  t.next_observations = FloatMatrix(n, 2);
  t.actions = FloatMatrix(n, 1);
  for (int64_t i = 0; i < n; ++i) {
    t.observations.at(i, 0) = static_cast<float>(i);
    t.next_observations.at(i, 0) = static_cast<float>(i + 1);
  }
  t.rewards.assign(static_cast<size_t>(n), reward);
  t.terminals.assign(static_cast<size_t>(n), 0);
  t.timeouts.assign(static_cast<size_t>(n), 0);
  return t;
}

int CountReward(const TransitionSample& s, float reward) {
  int count = 0;
  for (float r : s.rewards) count += r == reward;
  return count;
}

TEST(ReplayBufferTest, EveryBatchHasExactlyTheSyntheticShare) {
  TransitionStore real(2, 1, StateStats::Identity(2));
  TransitionStore synthetic(2, 1, StateStats::Identity(2));
  ASSERT_TRUE(real.Append(Tagged(1000, 1.0f)).ok());
  ASSERT_TRUE(synthetic.Append(Tagged(50, -1.0f)).ok());
  for (const auto& [ratio, expected] :
       {std::pair{0.5, 128}, std::pair{0.3, 77}, std::pair{0.0, 0}, std::pair{1.0, 256}}) {
    absl::StatusOr<MixedReplay> replay = MixedReplay::Create(&real, &synthetic, ratio, 256);
    ASSERT_TRUE(replay.ok()) << replay.status();
    EXPECT_EQ(replay->synthetic_per_batch(), expected) << "ratio " << ratio;
    Rng rng(1);
    TransitionSample batch;
    for (int b = 0; b < 50; ++b) {
      ASSERT_TRUE(replay->Sample(rng, &batch).ok());
      ASSERT_EQ(batch.size, 256);
      ASSERT_EQ(CountReward(batch, -1.0f), expected) << "ratio " << ratio << " batch " << b;
      ASSERT_EQ(CountReward(batch, 1.0f), 256 - expected);
    }
  }
}

TEST(ReplayBufferTest, SamplesAreUniformOverTheStore) {
  TransitionStore store(2, 1, StateStats::Identity(2));
  ASSERT_TRUE(store.Append(Tagged(4, 0.0f)).ok());
  absl::StatusOr<MixedReplay> replay = MixedReplay::Create(&store, nullptr, 0.0, 1000);
  ASSERT_TRUE(replay.ok());
  Rng rng(2);
  TransitionSample batch;
  ASSERT_TRUE(replay->Sample(rng, &batch).ok());
  int counts[4] = {0, 0, 0, 0};
  for (int64_t i = 0; i < batch.size; ++i) {
    const int row = static_cast<int>(batch.observations.at(i, 0));
    ++counts[row];
    // Each sampled row keeps its own next state.
    EXPECT_EQ(batch.next_observations.at(i, 0), row + 1.0f);
  }
  for (int c : counts) EXPECT_NEAR(c, 250, 60);
}

TEST(ReplayBufferTest, AnEmptySyntheticStoreIsAnErrorNotAnEmptyShare) {
  TransitionStore real(2, 1, StateStats::Identity(2));
  TransitionStore synthetic(2, 1, StateStats::Identity(2));
  ASSERT_TRUE(real.Append(Tagged(10, 1.0f)).ok());
  absl::StatusOr<MixedReplay> replay = MixedReplay::Create(&real, &synthetic, 0.5, 8);
  ASSERT_TRUE(replay.ok());
  Rng rng(3);
  TransitionSample batch;
  EXPECT_EQ(replay->Sample(rng, &batch).code(), absl::StatusCode::kFailedPrecondition);
}

TEST(ReplayBufferTest, CreateRejectsBadRatiosAndDisagreeingStores) {
  TransitionStore real(2, 1, StateStats::Identity(2));
  TransitionStore wide(3, 1, StateStats::Identity(3));
  EXPECT_FALSE(MixedReplay::Create(&real, &real, 1.5, 8).ok());
  EXPECT_FALSE(MixedReplay::Create(&real, &real, 0.5, 0).ok());
  EXPECT_FALSE(MixedReplay::Create(&real, nullptr, 0.5, 8).ok());
  const absl::StatusOr<MixedReplay> bad = MixedReplay::Create(&real, &wide, 0.5, 8);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("obs_dim 3"), std::string::npos) << bad.status();
}

TEST(ReplayBufferTest, AppendRejectsTransitionsOfTheWrongShapeAndKeepsWhatItHad) {
  TransitionStore store(2, 1, StateStats::Identity(2));
  ASSERT_TRUE(store.Append(Tagged(5, 0.0f)).ok());
  TransitionBatch bad = Tagged(3, 0.0f);
  bad.actions = FloatMatrix(3, 2);
  const absl::Status s = store.Append(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("actions"), std::string::npos) << s;
  TransitionBatch nan = Tagged(3, 0.0f);
  nan.next_observations.at(1, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(store.Append(nan).ok());
  EXPECT_EQ(store.size(), 5);
}

// D4RL's qlearning_dataset: no transition out of a timeout row (the next row is another
// episode) or out of the last row; next_observations, when stored, are used as they are.
TEST(ReplayBufferTest, DatasetTransitionsSkipTimeoutsAndTheLastRow) {
  Dataset d;
  d.observations = FloatMatrix(5, 1);
  d.actions = FloatMatrix(5, 1);
  for (int t = 0; t < 5; ++t) d.observations.at(t, 0) = static_cast<float>(t);
  d.rewards = {0, 1, 2, 3, 4};
  d.terminals = {0, 0, 0, 1, 0};
  d.timeouts = {0, 1, 0, 0, 0};
  const TransitionBatch t = DatasetTransitions(d);
  ASSERT_EQ(t.size(), 3);  // rows 0, 2, 3
  EXPECT_EQ(t.rewards, (std::vector<float>{0, 2, 3}));
  EXPECT_EQ(t.next_observations.data, (std::vector<float>{1, 3, 4}));
  EXPECT_EQ(t.terminals, (std::vector<uint8_t>{0, 0, 1}));

  d.next_observations = FloatMatrix(5, 1);
  EXPECT_EQ(DatasetTransitions(d).size(), 5);
}

TEST(ReplayBufferTest, StatesAreNormalisedWithTheRealDatasetsMeanAndStdPlusEpsilon) {
  FloatMatrix obs(2, 1);
  obs.at(0, 0) = 1.0f;
  obs.at(1, 0) = 3.0f;  // mean 2, population std 1
  const StateStats stats = StateStats::Fit(obs);
  TransitionStore store(1, 1, stats);
  TransitionBatch t;
  t.observations = FloatMatrix(1, 1);
  t.observations.at(0, 0) = 4.0f;
  t.next_observations = FloatMatrix(1, 1);
  t.actions = FloatMatrix(1, 1);
  t.rewards = {0};
  t.terminals = {1};
  ASSERT_TRUE(store.Append(t).ok());
  Rng rng(1);
  TransitionSample s;
  s.Resize(1, 1, 1);
  store.Sample(rng, 1, &s, 0);
  EXPECT_NEAR(s.observations.at(0, 0), 2.0 / 1.001, 1e-6);
  EXPECT_NEAR(s.next_observations.at(0, 0), -2.0 / 1.001, 1e-6);
  EXPECT_EQ(s.dones[0], 1.0f);
}

TEST(ReplayBufferTest, SamplingWhileAnotherThreadAppendsSeesOnlyWholeRows) {
  TransitionStore store(2, 1, StateStats::Identity(2));
  ASSERT_TRUE(store.Append(Tagged(10, 0.0f)).ok());
  std::thread writer([&] {
    for (int k = 0; k < 200; ++k) ASSERT_TRUE(store.Append(Tagged(100, 0.0f)).ok());
  });
  Rng rng(4);
  TransitionSample batch;
  batch.Resize(64, 2, 1);
  for (int k = 0; k < 500; ++k) {
    store.Sample(rng, 64, &batch, 0);
    for (int64_t i = 0; i < 64; ++i) {
      ASSERT_EQ(batch.next_observations.at(i, 0), batch.observations.at(i, 0) + 1.0f);
    }
  }
  writer.join();
  EXPECT_EQ(store.size(), 20010);
}

}  // namespace
}  // namespace rtdiff
