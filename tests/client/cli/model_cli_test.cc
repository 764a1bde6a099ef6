// End-to-end tests of `rtdiff model inspect`: a checkpoint written in-process, the real binary.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "common/checkpoint/checkpoint.h"
#include "tests/support/cli_runner.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

class ModelCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("rtdiff_model_cli_test_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
    dir_ = (root_ / "ckpt").string();

    ModelSpec spec;
    spec.env_name = "maze2d-umaze";
    spec.layout = {Direction::kReverse, /*obs_dim=*/4, /*action_dim=*/2, /*horizon=*/4};
    spec.net.width = 32;
    spec.net.depth = 2;
    NormalizerStats stats;
    stats.obs_mean = {1.5f, 2.0f, 0.0f, 0.0f};
    stats.obs_std = {0.7f, 0.9f, 1.3f, 1.1f};
    stats.action_mean = {0.0f, 0.0f};
    stats.action_std = {0.6f, 0.6f};
    stats.delta_mean = {0.0f, 0.0f, 0.0f, 0.0f};
    stats.delta_std = {0.03f, 0.03f, 0.2f, 0.2f};
    stats.reward_std = 0.4f;
    absl::StatusOr<std::unique_ptr<DiffusionModel>> model = DiffusionModel::Create(spec, stats, 1);
    ASSERT_TRUE(model.ok()) << model.status();
    TrainSummary summary;
    summary.steps_requested = summary.steps_done = 100;
    summary.final_loss = 0.5;
    summary.loss_log = {{100, 0.5, 0.0}};
    StatePool pool;
    pool.states = FloatMatrix(6, 4);
    pool.terminal.assign(6, 0);
    ASSERT_TRUE(SaveCheckpoint(dir_, **model, summary, pool, /*overwrite=*/false).ok());
  }
  void TearDown() override { fs::remove_all(root_); }

  fs::path root_;
  std::string dir_;
};

TEST_F(ModelCliTest, InspectJsonPrintsTheManifestOnTheLastLine) {
  const RunResult run = RunRtdiff("model inspect --json " + dir_);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const nlohmann::json manifest = nlohmann::json::parse(LastLine(run.output));
  EXPECT_EQ(manifest["schema_version"], 2);
  EXPECT_EQ(manifest["encoding"]["states"], "increments");
  EXPECT_EQ(manifest["direction"], "reverse");
  EXPECT_EQ(manifest["state_pool"]["rows"], 6);
  EXPECT_EQ(manifest["files"].size(), 3u);
}

TEST_F(ModelCliTest, InspectSummarisesTheCheckpoint) {
  const RunResult run = RunRtdiff("model inspect " + dir_);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* part :
       {"maze2d-umaze", "reverse, horizon 4", "width 32, depth 2", "parameters", "100/100 steps",
        "6 states", "weights.pt", "state_pool.bin", "loss_log.csv", "sha256"}) {
    EXPECT_NE(run.output.find(part), std::string::npos) << part << " not in:\n" << run.output;
  }
}

TEST_F(ModelCliTest, InspectOfACorruptCheckpointExitsOneNamingTheFile) {
  const fs::path weights = fs::path(dir_) / "weights.pt";
  fs::resize_file(weights, fs::file_size(weights) - 1);
  const RunResult run = RunRtdiff("model inspect --json " + dir_);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("rtdiff: " + weights.string() + ": "), std::string::npos) << run.output;
  EXPECT_EQ(LastLine(run.output), run.output.substr(0, run.output.size() - 1));  // one line
}

TEST_F(ModelCliTest, InspectOfAMissingDirectoryExitsOne) {
  const RunResult run = RunRtdiff("model inspect " + (root_ / "nope").string());
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("not found"), std::string::npos) << run.output;
}

}  // namespace
}  // namespace rtdiff
