#include "common/env/maze2d_env.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/base/rng.h"
#include "common/env/env_registry.h"

namespace rtdiff {
namespace {

class Maze2dEnvTest : public ::testing::Test {
 protected:
  std::unique_ptr<Maze2dEnv> MakeEnv(const char* name) {
    absl::StatusOr<EnvSpec> spec = FindEnvSpec(name);
    EXPECT_TRUE(spec.ok()) << spec.status();
    absl::StatusOr<std::unique_ptr<Maze2dEnv>> env = Maze2dEnv::Create(*spec);
    EXPECT_TRUE(env.ok()) << env.status();
    return std::move(env).value();
  }
};

// One physics step at full throttle changes the velocity by at most dt·gear/mass
// = 0.01·100/(1000·4/3·π·0.1³) ≈ 0.239.
constexpr double kMaxVelocityChangePerStep = 0.01 * 100.0 / (1000.0 * 4.0 / 3.0 * M_PI * 1e-3);

TEST_F(Maze2dEnvTest, RandomStepsNeverEnterAWallAndKeepVelocityClipped) {
  for (const char* name : {"maze2d-umaze", "maze2d-medium", "maze2d-large"}) {
    auto env = MakeEnv(name);
    Rng rng(7);
    Observation obs = env->Reset(1);
    double max_depth = 0.0, max_speed = 0.0;
    for (int t = 0; t < 10000; ++t) {
      if (t % 1000 == 0) obs = env->Reset(rng);
      const StepResult step = env->Step({rng.Uniform(-1, 1), rng.Uniform(-1, 1)});
      obs = step.obs;
      max_depth = std::max(max_depth, env->layout().DepthInsideWall(obs[0], obs[1]));
      max_speed = std::max({max_speed, std::abs(obs[2]), std::abs(obs[3])});
    }
    EXPECT_EQ(max_depth, 0.0) << name << ": the ball's centre entered a wall box";
    EXPECT_LE(max_speed, 5.0 + kMaxVelocityChangePerStep + 1e-9) << name;
  }
}

TEST_F(Maze2dEnvTest, ClipsVelocityBeforeEachStep) {
  auto env = MakeEnv("maze2d-umaze");
  env->SetState({3.0, 1.0, 0.0, 40.0});
  const StepResult step = env->Step({0.0, 0.0});
  // Velocity was clipped to 5 before the step; damping alone then slows it slightly.
  EXPECT_LE(std::abs(step.obs[3]), 5.0);
  EXPECT_GT(std::abs(step.obs[3]), 4.9);
}

TEST_F(Maze2dEnvTest, SparseRewardFiresExactlyWithinHalfOfTheGoal) {
  auto env = MakeEnv("maze2d-umaze");
  const auto goal = env->target();
  EXPECT_EQ(goal[0], 1.0);
  EXPECT_EQ(goal[1], 1.0);
  EXPECT_EQ(env->RewardAt(goal[0] + 0.4999, goal[1]), 1.0);
  EXPECT_EQ(env->RewardAt(goal[0] + 0.5, goal[1]), 1.0);
  EXPECT_EQ(env->RewardAt(goal[0] + 0.5001, goal[1]), 0.0);
  EXPECT_EQ(env->RewardAt(goal[0] + 0.3, goal[1] + 0.4), 1.0);  // distance exactly 0.5
  EXPECT_EQ(env->RewardAt(goal[0] + 0.3, goal[1] + 0.41), 0.0);
  // Along random rollouts, the reward of every step is the indicator of the new observation.
  Rng rng(3);
  env->Reset(5);
  int rewarded = 0;
  for (int t = 0; t < 5000; ++t) {
    if (t % 300 == 0) env->Reset(rng);
    const StepResult step = env->Step({rng.Uniform(-1, 1), rng.Uniform(-1, 1)});
    const double dist = std::hypot(step.obs[0] - goal[0], step.obs[1] - goal[1]);
    ASSERT_EQ(step.reward, dist <= 0.5 ? 1.0 : 0.0) << "step " << t;
    rewarded += step.reward > 0;
  }
  EXPECT_GT(rewarded, 0);
}

TEST_F(Maze2dEnvTest, DenseRewardIsExpOfMinusDistance) {
  auto env = MakeEnv("maze2d-umaze-dense");
  EXPECT_DOUBLE_EQ(env->RewardAt(1.0, 1.0), 1.0);
  EXPECT_DOUBLE_EQ(env->RewardAt(1.0, 3.0), std::exp(-2.0));
}

TEST_F(Maze2dEnvTest, SeededResetIsReproducibleAndNearAFreeCell) {
  auto env = MakeEnv("maze2d-medium");
  for (uint64_t seed = 0; seed < 50; ++seed) {
    const Observation a = env->Reset(seed);
    const Observation b = env->Reset(seed);
    EXPECT_EQ(a, b);
    const GridCell cell{static_cast<int>(std::lround(a[0])), static_cast<int>(std::lround(a[1]))};
    EXPECT_FALSE(env->layout().IsWall(cell));
    EXPECT_LE(std::abs(a[0] - cell.row), 0.1);
    EXPECT_LE(std::abs(a[1] - cell.col), 0.1);
  }
  EXPECT_NE(env->Reset(1), env->Reset(2));
}

TEST_F(Maze2dEnvTest, TruncatesAtTheEpisodeLimit) {
  for (auto [name, limit] : {std::pair{"maze2d-umaze", 300}, std::pair{"maze2d-medium", 600},
                             std::pair{"maze2d-large", 800}}) {
    auto env = MakeEnv(name);
    env->Reset(0);
    for (int t = 1; t <= limit; ++t) {
      const StepResult step = env->Step({0.0, 0.0});
      EXPECT_FALSE(step.terminal);
      ASSERT_EQ(step.truncated, t == limit) << name << " step " << t;
    }
  }
}

TEST_F(Maze2dEnvTest, SetStateThenStepIsDeterministic) {
  auto env = MakeEnv("maze2d-large");
  const Observation s{3.0, 4.0, 1.5, -2.0};
  env->SetState(s);
  EXPECT_EQ(env->GetObservation(), s);
  const StepResult a = env->Step({0.3, -0.7});
  env->SetState(s);
  const StepResult b = env->Step({0.3, -0.7});
  EXPECT_EQ(a.obs, b.obs);
  // Free motion: x advances by about v·dt.
  EXPECT_NEAR(a.obs[0], 3.0 + 1.5 * 0.01, 2e-3);
}

TEST(Maze2dEnvCreateTest, RejectsABadLayoutNamingTheEnv) {
  EnvSpec spec;
  spec.name = "custom";
  spec.layout = "###\\#Q#\\###";
  spec.max_episode_steps = 10;
  absl::StatusOr<std::unique_ptr<Maze2dEnv>> env = Maze2dEnv::Create(spec);
  ASSERT_FALSE(env.ok());
  EXPECT_NE(env.status().message().find("custom"), std::string::npos);
  EXPECT_NE(env.status().message().find("unknown tile 'Q'"), std::string::npos);
}

TEST(EnvRegistryTest, UnknownNameListsValidNames) {
  absl::StatusOr<EnvSpec> spec = FindEnvSpec("maze2d-huge");
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kNotFound);
  for (const std::string& name : EnvNames()) {
    EXPECT_NE(spec.status().message().find(name), std::string::npos) << name;
  }
  EXPECT_TRUE(FindEnvSpec("maze2d-large-dense-v1").ok());
}

TEST(EnvRegistryTest, NormalizedScoreMapsReferenceReturnsTo0And100) {
  const EnvSpec spec = *FindEnvSpec("maze2d-umaze");
  EXPECT_NEAR(NormalizedScore(spec, 23.85), 0.0, 1e-9);
  EXPECT_NEAR(NormalizedScore(spec, 161.86), 100.0, 1e-9);
}

}  // namespace
}  // namespace rtdiff
