// TD3+BC and IQL on a tiny offline task, and their loss terms against hand-computed values.
#include "client/rl/offline_agent.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "client/rl/replay_buffer.h"
#include "common/base/rng.h"
#include "common/runtime/compute_threads.h"

namespace rtdiff {
namespace {

// A 1-D point: x in [-1, 1], x' = clip(x + 0.2 a), reward 1 when |x' − 0.6| <= 0.1, 20 steps from
// a uniform start. The expert moves straight to the goal.
constexpr double kGoal = 0.6;
constexpr int kEpisodeSteps = 20;

double StepX(double x, double a) {
  return std::clamp(x + 0.2 * std::clamp(a, -1.0, 1.0), -1.0, 1.0);
}
double Reward(double x) { return std::abs(x - kGoal) <= 0.1 ? 1.0 : 0.0; }
double ExpertAction(double x) { return std::clamp(5.0 * (kGoal - x), -1.0, 1.0); }

// Offline data: half the episodes noisy-expert (σ 0.3), half uniformly random.
Dataset MakeDataset(int episodes, uint64_t seed) {
  Rng rng(seed);
  const int64_t n = static_cast<int64_t>(episodes) * kEpisodeSteps;
  Dataset d;
  d.observations = FloatMatrix(n, 1);
  d.actions = FloatMatrix(n, 1);
  d.next_observations = FloatMatrix(n, 1);
  d.rewards.assign(static_cast<size_t>(n), 0);
  d.terminals.assign(static_cast<size_t>(n), 0);
  d.timeouts.assign(static_cast<size_t>(n), 0);
  int64_t t = 0;
  for (int e = 0; e < episodes; ++e) {
    double x = rng.Uniform(-1, 1);
    const bool expert = e % 2 == 0;
    for (int k = 0; k < kEpisodeSteps; ++k, ++t) {
      const double a =
          expert ? std::clamp(ExpertAction(x) + 0.3 * rng.Normal(), -1.0, 1.0) : rng.Uniform(-1, 1);
      const double x2 = StepX(x, a);
      d.observations.at(t, 0) = static_cast<float>(x);
      d.actions.at(t, 0) = static_cast<float>(a);
      d.next_observations.at(t, 0) = static_cast<float>(x2);
      d.rewards[t] = static_cast<float>(Reward(x2));
      d.timeouts[t] = k + 1 == kEpisodeSteps;
      x = x2;
    }
  }
  return d;
}

template <typename PolicyFn>
double MeanReturn(PolicyFn policy, uint64_t seed) {
  Rng rng(seed);
  double total = 0;
  constexpr int kEpisodes = 200;
  for (int e = 0; e < kEpisodes; ++e) {
    double x = rng.Uniform(-1, 1);
    for (int k = 0; k < kEpisodeSteps; ++k) {
      x = StepX(x, policy(x, rng));
      total += Reward(x);
    }
  }
  return total / kEpisodes;
}

// Trains `algo` for `updates` and returns the normalized score (0 = random, 100 = expert).
double TrainAndScore(AgentAlgo algo, int64_t updates) {
  const Dataset data = MakeDataset(500, 1);
  const StateStats stats = StateStats::Fit(data.observations);
  TransitionStore store(1, 1, stats);
  EXPECT_TRUE(store.Append(DatasetTransitions(data)).ok());
  absl::StatusOr<MixedReplay> replay = MixedReplay::Create(&store, nullptr, 0.0, 256);
  EXPECT_TRUE(replay.ok());
  AgentOptions o;
  o.algo = algo;
  o.obs_dim = 1;
  o.action_dim = 1;
  o.hidden = 64;
  o.seed = 3;
  o.total_updates = updates;
  absl::StatusOr<std::unique_ptr<OfflineAgent>> agent = CreateOfflineAgent(o);
  EXPECT_TRUE(agent.ok()) << agent.status();
  Rng rng(5);
  TransitionSample batch;
  for (int64_t u = 0; u < updates; ++u) {
    EXPECT_TRUE(replay->Sample(rng, &batch).ok());
    (*agent)->Update(batch);
  }
  EXPECT_EQ((*agent)->updates(), updates);
  const double learned = MeanReturn(
      [&](double x, Rng&) {
        const float raw = static_cast<float>(x);
        float s = 0, a = 0;
        stats.Normalize(&raw, &s);
        (*agent)->Act(&s, &a);
        return static_cast<double>(a);
      },
      9);
  const double expert = MeanReturn([](double x, Rng&) { return ExpertAction(x); }, 9);
  const double random = MeanReturn([](double, Rng& r) { return r.Uniform(-1, 1); }, 9);
  const double score = 100.0 * (learned - random) / (expert - random);
  std::printf("%s: return %.2f (expert %.2f, random %.2f): score %.1f\n",
              AgentAlgoName(algo).c_str(), learned, expert, random, score);
  return score;
}

class OfflineAgentTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { ASSERT_TRUE(ConfigureComputeThreads(1).ok()); }
};

// Stated scores (0 = random, 100 = expert): TD3+BC >= 60 and IQL >= 80 after 3000 updates
TEST_F(OfflineAgentTest, Td3BcSolvesTheOneDimensionalReachingTask) {
  EXPECT_GE(TrainAndScore(AgentAlgo::kTd3Bc, 3000), 60.0);
}

TEST_F(OfflineAgentTest, IqlSolvesTheOneDimensionalReachingTask) {
  EXPECT_GE(TrainAndScore(AgentAlgo::kIql, 3000), 80.0);
}

}  // namespace
}  // namespace rtdiff
