// A short online SAC run on hopper and D4RL's dataset procedure on top of it: the run's files,
// every level's rows and flags, and the refusals of a bad level, a missing run or a run of
// another env.
#include "client/rl/locomotion_datasets.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "client/rl/online_training.h"
#include "common/data/d4rl_hdf5.h"
#include "common/runtime/compute_threads.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

class LocomotionDatasetsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ASSERT_TRUE(ConfigureComputeThreads(1).ok());
    root_ = new testing::ScratchDir("locomotion_datasets_test");
    OnlineTrainingOptions o;
    o.env = "hopper";
    o.steps = 3000;
    o.warmup_steps = 1000;
    o.eval_every = 1500;
    o.eval_episodes = 2;
    o.hidden = 64;
    o.out_dir = Run();
    absl::StatusOr<OnlineTrainingReport> report = TrainOnline(o);
    ASSERT_TRUE(report.ok()) << report.status();
    report_ = new OnlineTrainingReport(*report);
  }
  static void TearDownTestSuite() {
    delete root_;
    delete report_;
  }
  static std::string Run() { return root_->Path("sac-hopper"); }

  static void ExpectD4rlFlags(const Dataset& d) {
    ASSERT_FALSE(d.next_observations.empty());
    ASSERT_EQ(d.qpos.rows, d.size());
    ASSERT_EQ(d.qvel.rows, d.size());
    ASSERT_EQ(static_cast<int64_t>(d.action_log_probs.size()), d.size());
    for (int64_t t = 0; t < d.size(); ++t) {
      ASSERT_FALSE(d.terminals[t] && d.timeouts[t]) << "row " << t << " is both";
      // qpos[1:] of the state before the step is the observation's head.
      ASSERT_FLOAT_EQ(d.qpos.at(t, 1), d.observations.at(t, 0)) << t;
    }
  }

  static testing::ScratchDir* root_;
  static OnlineTrainingReport* report_;
};
testing::ScratchDir* LocomotionDatasetsTest::root_ = nullptr;
OnlineTrainingReport* LocomotionDatasetsTest::report_ = nullptr;

TEST_F(LocomotionDatasetsTest, AnOnlineRunWritesItsCurvePoliciesAndEveryTransition) {
  EXPECT_EQ(report_->env_steps, 3000);
  EXPECT_EQ(report_->updates, 2000);  // one per step after the warm-up
  ASSERT_EQ(report_->curve.size(), 2u);
  for (const OnlineEvaluationPoint& p : report_->curve) {
    EXPECT_TRUE(fs::exists(fs::path(Run()) / p.policy_path)) << p.policy_path;
  }
  absl::StatusOr<Dataset> replay = ReadD4rlFile((fs::path(Run()) / "replay.hdf5").string());
  ASSERT_TRUE(replay.ok()) << replay.status();
  EXPECT_EQ(replay->size(), report_->transitions);
  EXPECT_EQ(replay->size() + report_->diverged_steps, 3000);
  EXPECT_EQ(replay->env_name, "hopper");
  ExpectD4rlFlags(*replay);
  // The warm-up's actions are uniform: their log-probability is −3·log 2.
  EXPECT_FLOAT_EQ(replay->action_log_probs[0], static_cast<float>(-3 * std::log(2.0)));
  absl::StatusOr<OnlineTrainingReport> read = ReadOnlineReport(Run());
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->curve.back().transitions, replay->size());
}

TEST_F(LocomotionDatasetsTest, RandomAndExpertLevelsFollowD4rlsProcedure) {
  const EnvSpec spec = *FindEnvSpec("hopper");
  LocomotionDatasetOptions o;
  o.level = "random";
  o.steps = 3000;
  absl::StatusOr<Dataset> random = GenerateLocomotionDataset(spec, o);
  ASSERT_TRUE(random.ok()) << random.status();
  EXPECT_EQ(random->size(), 3000);
  EXPECT_EQ(random->level, "random");
  ExpectD4rlFlags(*random);
  EXPECT_NEAR(random->behavior_normalized_score, 1.2, 1.0);  // D4RL-normalized uniform policy
  o.level = "expert";
  o.policy_run = Run();
  LocomotionDatasetInfo info;
  absl::StatusOr<Dataset> expert = GenerateLocomotionDataset(spec, o, &info);
  ASSERT_TRUE(expert.ok()) << expert.status();
  EXPECT_EQ(expert->size(), 3000);
  EXPECT_EQ(info.checkpoint_steps, 3000);  // the run's last checkpoint
  ExpectD4rlFlags(*expert);
  EXPECT_TRUE(std::isfinite(expert->behavior_return));
}

TEST_F(LocomotionDatasetsTest, MediumNeedsACheckpointAtTheMediumLevel) {
  LocomotionDatasetOptions o;
  o.level = "medium";
  o.steps = 1000;
  o.policy_run = Run();
  // 3000 steps are far from hopper's medium level (normalized 45): the run is named, with its best.
  const absl::Status status = GenerateLocomotionDataset(*FindEnvSpec("hopper"), o).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_NE(status.message().find("medium level"), std::string::npos) << status;
  EXPECT_NE(status.message().find(Run()), std::string::npos) << status;
}

TEST_F(LocomotionDatasetsTest, BadLevelsRunsAndEnvsAreRefusedNamingThem) {
  const EnvSpec hopper = *FindEnvSpec("hopper");
  LocomotionDatasetOptions o;
  o.level = "mediocre";
  absl::Status s = GenerateLocomotionDataset(hopper, o).status();
  EXPECT_NE(s.message().find("random, medium, medium-replay, expert, medium-expert"),
            std::string::npos)
      << s;
  o.level = "medium";
  s = GenerateLocomotionDataset(hopper, o).status();
  EXPECT_NE(s.message().find("--policy-checkpoint"), std::string::npos) << s;
  o.policy_run = Run();
  s = GenerateLocomotionDataset(*FindEnvSpec("walker2d"), o).status();
  EXPECT_NE(s.message().find("is a run on hopper, not walker2d"), std::string::npos) << s;
  o.policy_run = root_->Path("nowhere");
  s = GenerateLocomotionDataset(hopper, o).status();
  EXPECT_NE(s.message().find("nowhere"), std::string::npos) << s;
  o.level = "random";
  s = GenerateLocomotionDataset(*FindEnvSpec("maze2d-umaze"), o).status();
  EXPECT_NE(s.message().find("maze2d-umaze has its own procedure"), std::string::npos) << s;
}

}  // namespace
}  // namespace rtdiff
