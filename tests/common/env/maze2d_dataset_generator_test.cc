#include "common/env/maze2d_dataset_generator.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/env/maze2d_env.h"

namespace rtdiff {
namespace {

class Maze2dDatasetGeneratorTest : public ::testing::Test {
 protected:
  Dataset Generate(int64_t steps, uint64_t seed, double noise = 0.0) {
    Maze2dGeneratorOptions options;
    options.steps = steps;
    options.seed = seed;
    options.action_noise = noise;
    absl::StatusOr<Dataset> d = GenerateMaze2dDataset(spec_, options);
    EXPECT_TRUE(d.ok()) << d.status();
    return std::move(d).value();
  }
  EnvSpec spec_ = *FindEnvSpec("maze2d-umaze");
};

TEST_F(Maze2dDatasetGeneratorTest, ProducesTheD4rlKeysAndValidData) {
  const Dataset d = Generate(20000, 0);
  EXPECT_TRUE(ValidateDataset(d, "generated").ok());
  EXPECT_EQ(d.size(), 20000);
  EXPECT_EQ(d.obs_dim(), 4);
  EXPECT_EQ(d.action_dim(), 2);
  EXPECT_EQ(d.goals.rows, 20000);
  EXPECT_EQ(d.qpos.rows, 20000);
  EXPECT_EQ(d.qvel.rows, 20000);
  for (uint8_t t : d.terminals) ASSERT_EQ(t, 0);
  // The controller reaches many goals: episodes are marked in timeouts.
  const auto episodes = SplitEpisodes(d);
  EXPECT_GT(episodes.size(), 40u);
  for (const auto& e : episodes) EXPECT_LE(e.length(), spec_.max_episode_steps + 1);
}

TEST_F(Maze2dDatasetGeneratorTest, ConsecutiveRowsAreRealMujocoTransitions) {
  const Dataset d = Generate(5000, 3, 0.5);
  auto env = std::move(Maze2dEnv::Create(spec_)).value();
  double max_error = 0.0;
  for (int64_t t = 0; t + 1 < d.size(); ++t) {
    const float* s = d.observations.row(t);
    env->SetState({s[0], s[1], s[2], s[3]});
    const StepResult step = env->Step({d.actions.at(t, 0), d.actions.at(t, 1)});
    for (int i = 0; i < 4; ++i) {
      max_error = std::max(max_error, std::abs(step.obs[i] - d.observations.at(t + 1, i)));
    }
  }
  // Only float32 storage of s and a separates replay from the recorded run.
  EXPECT_LT(max_error, 1e-4);
}

// D4RL relabels Maze2D rewards for the evaluation goal (relabel_maze2d_rewards.py: the env's fixed
// target, the G cell), not for the goal the controller was driving to on that row.
TEST_F(Maze2dDatasetGeneratorTest, RewardsAreRelabelledForTheEvaluationGoal) {
  const Dataset d = Generate(20000, 1);
  const EnvSpec spec = *FindEnvSpec("maze2d-umaze");
  auto env = std::move(Maze2dEnv::Create(spec)).value();
  const std::array<double, 2> g = env->target();
  const MazeLayout& layout = env->layout();
  EXPECT_DOUBLE_EQ(g[0], layout.goal().row);
  EXPECT_DOUBLE_EQ(g[1], layout.goal().col);
  int64_t positive = 0, rewarded_elsewhere = 0;
  for (int64_t t = 0; t < d.size(); ++t) {
    const double dist = std::hypot(d.observations.at(t, 0) - g[0], d.observations.at(t, 1) - g[1]);
    ASSERT_EQ(d.rewards[t], dist <= 0.5 ? 1.0f : 0.0f) << "row " << t;
    positive += d.rewards[t] > 0;
    // A row whose own goal was reached far from G earns nothing.
    const double own = std::hypot(d.observations.at(t, 0) - d.goals.at(t, 0),
                                  d.observations.at(t, 1) - d.goals.at(t, 1));
    rewarded_elsewhere += own <= 0.5 && dist > 0.5 && d.rewards[t] > 0;
  }
  EXPECT_GT(positive, 500);
  EXPECT_EQ(rewarded_elsewhere, 0);
}

TEST_F(Maze2dDatasetGeneratorTest, SameSeedSameDataDifferentSeedDifferentData) {
  const Dataset a = Generate(3000, 9);
  const Dataset b = Generate(3000, 9);
  const Dataset c = Generate(3000, 10);
  EXPECT_EQ(a.observations.data, b.observations.data);
  EXPECT_EQ(a.actions.data, b.actions.data);
  EXPECT_NE(a.observations.data, c.observations.data);
}

TEST_F(Maze2dDatasetGeneratorTest, ActionNoiseChangesActionsButKeepsThemClipped) {
  const Dataset d = Generate(5000, 2, 0.5);
  for (float a : d.actions.data) {
    ASSERT_LE(std::abs(a), 1.0f);
  }
  const Dataset clean = Generate(5000, 2, 0.0);
  EXPECT_NE(d.actions.data, clean.actions.data);
}

TEST_F(Maze2dDatasetGeneratorTest, RejectsNonPositiveStepsAndNegativeNoise) {
  Maze2dGeneratorOptions options;
  options.steps = 0;
  absl::StatusOr<Dataset> d = GenerateMaze2dDataset(spec_, options);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("steps"), std::string::npos);
  options.steps = 10;
  options.action_noise = -1;
  d = GenerateMaze2dDataset(spec_, options);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("action_noise"), std::string::npos);
}

}  // namespace
}  // namespace rtdiff
