// End-to-end tests of `rtdiff model inspect`: a checkpoint written in-process, the real binary.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/support/checkpoint_fixture.h"
#include "tests/support/cli_runner.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

class ModelCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_.path();
    dir_ = (root_ / "ckpt").string();

    const absl::StatusOr<std::string> made = testing::MakeTinyCheckpoint(dir_);
    ASSERT_TRUE(made.ok()) << made.status();
  }

  testing::ScratchDir scratch_{"model_cli_test"};  // first: outlives what uses its files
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
  EXPECT_EQ(manifest["state_pool"]["rows"], 20);
  EXPECT_EQ(manifest["files"].size(), 3u);
}

TEST_F(ModelCliTest, InspectSummarisesTheCheckpoint) {
  const RunResult run = RunRtdiff("model inspect " + dir_);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* part :
       {"maze2d-umaze", "reverse, horizon 4", "width 16, depth 1", "parameters", "1/1 steps",
        "20 states", "weights.pt", "state_pool.bin", "loss_log.csv", "sha256"}) {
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
