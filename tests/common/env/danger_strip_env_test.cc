#include "common/env/danger_strip_env.h"

#include <gtest/gtest.h>

#include <cmath>

namespace rtdiff {
namespace {

class DangerStripEnvTest : public ::testing::Test {
 protected:
  static Dataset Generate(int64_t episodes, uint64_t seed, double noise) {
    DangerStripDatasetOptions options;
    options.episodes = episodes;
    options.seed = seed;
    options.action_noise = noise;
    absl::StatusOr<Dataset> d = GenerateDangerStripDataset(options);
    EXPECT_TRUE(d.ok()) << d.status();
    return std::move(d).value();
  }
  static bool InAnyCorridor(const float* s) {
    return kDangerStripBottomCorridor.Contains(s[0], s[1]) ||
           kDangerStripRightCorridor.Contains(s[0], s[1]) ||
           kDangerStripTopCorridor.Contains(s[0], s[1]);
  }
};

TEST_F(DangerStripEnvTest, EnteringTheStripGivesMinusTenAndEndsTheEpisode) {
  struct Case {
    DangerStripState from;
    DangerStripAction action;
  };
  const Case cases[] = {
      {{3.0, 4.3}, {0.0, 1.0}},   // from below
      {{0.5, 5.7}, {0.0, -1.0}},  // from above, at the left wall
      {{6.2, 5.0}, {-1.0, 0.0}},  // from the free side on the right
      {{5.6, 4.3}, {1.0, 1.0}},   // diagonally into the corner
  };
  for (const Case& c : cases) {
    DangerStripEnv env;
    env.Reset(0);
    env.SetState(c.from);
    const DangerStripStep step = env.Step(c.action);
    EXPECT_TRUE(InDangerStrip(step.state[0], step.state[1]));
    EXPECT_EQ(step.reward, -10.0) << c.from[0] << "," << c.from[1];
    EXPECT_TRUE(step.terminal);
    EXPECT_FALSE(step.truncated);
  }
  // Just beside the strip nothing happens.
  const DangerStripStep beside = DangerStripTransition({6.6, 5.0}, {-0.1, 0.0});
  EXPECT_FALSE(beside.terminal);
  EXPECT_GE(beside.reward, 0.0);
}

TEST_F(DangerStripEnvTest, ApproachingTheGoalIsRewardedAndReachingItEndsTheEpisode) {
  const DangerStripStep closer = DangerStripTransition({9.0, 9.0}, {-1.0, 0.0});
  EXPECT_EQ(closer.reward, 1.0);
  EXPECT_FALSE(closer.terminal);
  const DangerStripStep away = DangerStripTransition({2.0, 1.0}, {1.0, 0.0});
  EXPECT_EQ(away.reward, 0.0);
  EXPECT_FALSE(away.terminal);
  const DangerStripStep standing = DangerStripTransition({5.0, 8.0}, {0.0, 0.0});
  EXPECT_EQ(standing.reward, 0.0);
  const DangerStripStep arrive = DangerStripTransition({1.5, 7.7}, {0.0, -1.0});
  EXPECT_TRUE(InDangerStripGoal(arrive.state[0], arrive.state[1]));
  EXPECT_EQ(arrive.reward, 1.0);
  EXPECT_TRUE(arrive.terminal);
}

TEST_F(DangerStripEnvTest, StepsAreBoundedAndClippedToTheArena) {
  const DangerStripStep big = DangerStripTransition({5.0, 8.0}, {7.0, -3.0});
  EXPECT_DOUBLE_EQ(big.state[0], 5.25);
  EXPECT_DOUBLE_EQ(big.state[1], 7.75);
  const DangerStripStep wall = DangerStripTransition({9.9, 0.2}, {1.0, -1.0});
  EXPECT_DOUBLE_EQ(wall.state[0], 10.0);
  EXPECT_DOUBLE_EQ(wall.state[1], 0.0);
}

TEST_F(DangerStripEnvTest, TruncatesOnTheStepThatReachesTheLimit) {
  DangerStripEnv env;
  const DangerStripState start = env.Reset(4);
  EXPECT_TRUE(kDangerStripStart.Contains(start[0], start[1]));
  for (int t = 1; t <= kDangerStripEpisodeLimit; ++t) {
    const DangerStripStep step = env.Step({0.0, 0.0});
    ASSERT_FALSE(step.terminal);
    EXPECT_EQ(step.truncated, t == kDangerStripEpisodeLimit) << t;
  }
}

TEST_F(DangerStripEnvTest, DatasetNeverCoversTheGapAndNeverEntersTheStrip) {
  for (double noise : {0.0, 0.5, 2.0}) {
    const Dataset d = Generate(300, 7, noise);
    ASSERT_TRUE(ValidateDataset(d, "generated").ok());
    EXPECT_EQ(d.env_name, "danger-strip");
    for (const FloatMatrix* m : {&d.observations, &d.next_observations}) {
      for (int64_t t = 0; t < m->rows; ++t) {
        const float* s = m->row(t);
        ASSERT_FALSE(InDangerStripGap(s[0], s[1])) << "noise " << noise << " row " << t;
        ASSERT_FALSE(InDangerStrip(s[0], s[1])) << "noise " << noise << " row " << t;
        ASSERT_TRUE(InAnyCorridor(s)) << "noise " << noise << " row " << t;
      }
    }
    for (float r : d.rewards) ASSERT_GE(r, 0.0f);
    const DangerStripVisits v = CountDangerStripVisits(d).value();
    EXPECT_EQ(v.danger_states, 0);
    EXPECT_EQ(v.gap_states, 0);
    EXPECT_EQ(v.trajectories, 300);
    // With moderate noise every episode completes the detour and ends at the goal; with heavy
    // noise some run into the step limit instead.
    int64_t goals = 0;
    for (uint8_t t : d.terminals) goals += t;
    if (noise <= 0.5) {
      EXPECT_EQ(goals, 300) << "noise " << noise;
    }
  }
}

TEST_F(DangerStripEnvTest, DatasetCoversAllThreeLegsOfTheDetour) {
  const Dataset d = Generate(50, 1, 0.5);
  int64_t bottom_far_right = 0, right_middle = 0, top_middle = 0;
  for (int64_t t = 0; t < d.size(); ++t) {
    const float x = d.observations.at(t, 0), y = d.observations.at(t, 1);
    bottom_far_right += x > 5.0 && y < 2.5;
    right_middle += x > 7.5 && y > 4.0 && y < 6.0;
    top_middle += x > 4.0 && x < 6.0 && y > 7.5;
  }
  EXPECT_GT(bottom_far_right, 50 * 5);
  EXPECT_GT(right_middle, 50 * 3);
  EXPECT_GT(top_middle, 50 * 3);
}

TEST_F(DangerStripEnvTest, DatasetRowsAreTransitionsOfTheEnv) {
  const Dataset d = Generate(20, 3, 0.5);
  const auto episodes = SplitEpisodes(d);
  ASSERT_EQ(episodes.size(), 20u);
  for (int64_t t = 0; t < d.size(); ++t) {
    const DangerStripStep step =
        DangerStripTransition({d.observations.at(t, 0), d.observations.at(t, 1)},
                              {d.actions.at(t, 0), d.actions.at(t, 1)});
    // float32 storage of s and a is the only difference.
    ASSERT_NEAR(step.state[0], d.next_observations.at(t, 0), 1e-5);
    ASSERT_NEAR(step.state[1], d.next_observations.at(t, 1), 1e-5);
    ASSERT_EQ(static_cast<float>(step.reward), d.rewards[t]) << t;
    ASSERT_EQ(step.terminal, d.terminals[t] == 1) << t;
  }
  for (const EpisodeRange& e : episodes) {
    const float* first = d.observations.row(e.begin);
    EXPECT_TRUE(kDangerStripStart.Contains(first[0], first[1]));
    for (int64_t t = e.begin + 1; t < e.end; ++t) {
      ASSERT_EQ(d.observations.at(t, 0), d.next_observations.at(t - 1, 0));
      ASSERT_EQ(d.observations.at(t, 1), d.next_observations.at(t - 1, 1));
    }
  }
}

TEST_F(DangerStripEnvTest, SameSeedGivesTheSameDatasetAndAnotherSeedDoesNot) {
  const Dataset a = Generate(30, 11, 0.5);
  const Dataset b = Generate(30, 11, 0.5);
  const Dataset c = Generate(30, 12, 0.5);
  EXPECT_EQ(a.observations.data, b.observations.data);
  EXPECT_EQ(a.actions.data, b.actions.data);
  EXPECT_EQ(a.rewards, b.rewards);
  EXPECT_EQ(a.terminals, b.terminals);
  EXPECT_NE(a.observations.data, c.observations.data);
  DangerStripEnv e1, e2;
  EXPECT_EQ(e1.Reset(5), e2.Reset(5));
}

TEST_F(DangerStripEnvTest, CountsStripAndGapVisitsOfTransitions) {
  Dataset d;
  d.observations = FloatMatrix(4, 2);
  d.next_observations = FloatMatrix(4, 2);
  d.observations.data = {3.0f, 4.2f, 3.0f, 4.7f, 9.0f, 5.0f, 5.0f, 3.0f};
  d.next_observations.data = {3.0f, 4.7f, 3.0f, 5.2f, 8.5f, 5.0f, 9.0f, 3.0f};
  d.actions = FloatMatrix(4, 2);
  d.rewards = {0, 0, 0, 0};
  d.terminals = {0, 1, 0, 0};
  d.timeouts = {0, 0, 0, 1};
  const DangerStripVisits v = CountDangerStripVisits(d).value();
  EXPECT_EQ(v.transitions, 4);
  EXPECT_EQ(v.danger_entries, 1);
  EXPECT_EQ(v.danger_states, 2);
  EXPECT_EQ(v.gap_entries, 0);  // the first two start in the gap already
  EXPECT_EQ(v.gap_states, 2);
  EXPECT_EQ(v.trajectories, 2);
  EXPECT_EQ(v.trajectories_in_danger, 1);
  d.next_observations = FloatMatrix();
  EXPECT_FALSE(CountDangerStripVisits(d).ok());
}

TEST_F(DangerStripEnvTest, RejectsBadGeneratorOptions) {
  DangerStripDatasetOptions options;
  options.episodes = 0;
  absl::StatusOr<Dataset> d = GenerateDangerStripDataset(options);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("episodes"), std::string::npos);
  options.episodes = 1;
  options.action_noise = -1.0;
  d = GenerateDangerStripDataset(options);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("action_noise"), std::string::npos);
}

}  // namespace
}  // namespace rtdiff
