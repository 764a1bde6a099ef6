// SAC on a contextual bandit it must solve, its temperature tuning, and its policy files.
#include "client/rl/sac_agent.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>

#include "common/base/rng.h"
#include "common/runtime/compute_threads.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

// One-step episodes (done = 1): the best action for state s is a* = 0.8·s (s in [−1, 1]), the
// reward −(a − a*)². A critic that learns r(s, a) and a policy that climbs it put tanh(mean)
// near a*.
TransitionSample Batch(Rng& rng, SacAgent& agent, int64_t n) {
  TransitionSample b;
  b.Resize(n, 1, 1);
  for (int64_t i = 0; i < n; ++i) {
    const float s = static_cast<float>(rng.Uniform(-1, 1));
    float a = 0, log_prob = 0;
    agent.Sample(&s, &a, &log_prob);  // on-policy data, as online SAC collects it
    if (rng.Uniform() < 0.3) a = static_cast<float>(rng.Uniform(-1, 1));
    b.observations.row(i)[0] = s;
    b.actions.row(i)[0] = a;
    b.rewards[static_cast<size_t>(i)] = -(a - 0.8f * s) * (a - 0.8f * s);
    b.next_observations.row(i)[0] = s;
    b.dones[static_cast<size_t>(i)] = 1;
  }
  return b;
}

std::unique_ptr<SacAgent> Make(uint64_t seed, int64_t hidden = 64) {
  SacOptions o;
  o.obs_dim = 1;
  o.action_dim = 1;
  o.hidden = hidden;
  o.seed = seed;
  o.lr = 1e-3;
  auto agent = SacAgent::Create(o);
  EXPECT_TRUE(agent.ok()) << agent.status();
  return std::move(agent).value();
}

TEST(SacAgentTest, LearnsTheBestActionOfAContextualBandit) {
  ASSERT_TRUE(ConfigureComputeThreads(1).ok());
  auto agent = Make(3);
  Rng rng(5);
  double error_before = 0, error_after = 0;
  for (float s : {-0.75f, -0.25f, 0.25f, 0.75f}) {
    float a = 0;
    agent->ActDeterministic(&s, &a);
    error_before += std::abs(a - 0.8f * s);
  }
  SacUpdateStats stats;
  for (int u = 0; u < 1500; ++u) stats = agent->Update(Batch(rng, *agent, 64));
  for (float s : {-0.75f, -0.25f, 0.25f, 0.75f}) {
    float a = 0;
    agent->ActDeterministic(&s, &a);
    error_after += std::abs(a - 0.8f * s);
  }
  EXPECT_LT(error_after / 4, 0.12) << "before " << error_before / 4;
  EXPECT_LT(error_after, 0.5 * error_before);
  // Entropy tuning toward −|A| = −1: α has moved off 1 and the policy's entropy is finite.
  EXPECT_NE(stats.alpha, 1.0);
  EXPECT_TRUE(std::isfinite(stats.entropy));
  EXPECT_EQ(agent->updates(), 1500);
}

TEST(SacAgentTest, SampledActionsStayInBoundsWithTheirLogProbability) {
  auto agent = Make(1);
  Rng rng(2);
  for (int i = 0; i < 200; ++i) {
    const float s = static_cast<float>(rng.Uniform(-1, 1));
    float a = 0, log_prob = 0;
    agent->Sample(&s, &a, &log_prob);
    EXPECT_GT(a, -1.0f);
    EXPECT_LT(a, 1.0f);
    EXPECT_TRUE(std::isfinite(log_prob));
  }
}

TEST(SacAgentTest, APolicyFileRoundTripsAndAWrongOneIsRefusedNamingIt) {
  const testing::ScratchDir scratch("sac_agent_test");
  const fs::path& dir = scratch.path();
  auto trained = Make(7);
  Rng rng(9);
  for (int u = 0; u < 20; ++u) trained->Update(Batch(rng, *trained, 32));
  const std::string path = (dir / "policy.pt").string();
  ASSERT_TRUE(trained->SavePolicy(path).ok());
  auto fresh = Make(8);
  ASSERT_TRUE(fresh->LoadPolicy(path).ok());
  for (float s : {-0.5f, 0.1f, 0.9f}) {
    float a = 0, b = 0;
    trained->ActDeterministic(&s, &a);
    fresh->ActDeterministic(&s, &b);
    EXPECT_EQ(a, b) << s;
  }
  auto wider = Make(8, /*hidden=*/32);
  const absl::Status shapes = wider->LoadPolicy(path);
  EXPECT_EQ(shapes.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(shapes.message().find(path), std::string::npos) << shapes;
  std::ofstream(dir / "junk.pt") << "not a policy";
  const absl::Status junk = fresh->LoadPolicy((dir / "junk.pt").string());
  EXPECT_EQ(junk.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(junk.message().find("junk.pt: not a policy file"), std::string::npos) << junk;
}

TEST(SacAgentTest, BadOptionsAreRefusedNamingTheField) {
  SacOptions o;
  o.obs_dim = 3;
  o.action_dim = 0;
  EXPECT_NE(SacAgent::Create(o).status().message().find("action_dim"), std::string::npos);
  o.action_dim = 1;
  o.tau = 0;
  EXPECT_NE(SacAgent::Create(o).status().message().find("tau"), std::string::npos);
}

}  // namespace
}  // namespace rtdiff
