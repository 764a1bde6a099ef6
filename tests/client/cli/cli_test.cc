// End-to-end tests of the `rtdiff` binary: real processes, real files.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "common/data/d4rl_hdf5.h"
#include "tests/support/cli_runner.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = scratch_.path(); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  testing::ScratchDir scratch_{"cli_test"};  // first: outlives what uses its files
  fs::path dir_;
};

TEST_F(CliTest, GeneratesADatasetThatInspectDescribes) {
  const std::string out = Path("umaze.hdf5");
  RunResult gen =
      RunRtdiff("dataset generate --env maze2d-umaze --steps 5000 --seed 3 --out " + out);
  ASSERT_EQ(gen.exit_code, 0) << gen.output;
  ASSERT_TRUE(fs::exists(out));
  absl::StatusOr<Dataset> d = ReadD4rlFile(out);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->size(), 5000);

  RunResult inspect = RunRtdiff("dataset inspect --json " + out);
  ASSERT_EQ(inspect.exit_code, 0) << inspect.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(inspect.output));
  EXPECT_EQ(j["num_steps"], 5000);
  EXPECT_EQ(j["shapes"]["observations"], nlohmann::json({5000, 4}));
  EXPECT_EQ(j["episodes"]["count"].get<size_t>(), SplitEpisodes(*d).size());
  EXPECT_EQ(j["observations"]["mean"].size(), 4u);
  double reward_sum = 0;
  for (float r : d->rewards) reward_sum += r;
  EXPECT_DOUBLE_EQ(j["reward_sum"].get<double>(), reward_sum);

  RunResult text = RunRtdiff("dataset inspect " + out);
  ASSERT_EQ(text.exit_code, 0);
  EXPECT_NE(text.output.find("episodes:"), std::string::npos);
  EXPECT_NE(text.output.find("reward sum"), std::string::npos);
}

TEST_F(CliTest, UnknownEnvIsAUsageErrorListingValidNames) {
  RunResult r = RunRtdiff("dataset generate --env maze2d-huge --steps 10 --out " + Path("x.hdf5"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--env"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("maze2d-umaze, maze2d-medium, maze2d-large"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(Path("x.hdf5")));
  RunResult rollout = RunRtdiff("env rollout --env nope --policy random");
  EXPECT_EQ(rollout.exit_code, 2);
  EXPECT_NE(rollout.output.find("valid names"), std::string::npos);
}

TEST_F(CliTest, NonPositiveStepsAreRefused) {
  for (const char* steps : {"0", "-5"}) {
    RunResult r = RunRtdiff(std::string("dataset generate --env maze2d-umaze --steps ") + steps +
                            " --out " + Path("x.hdf5"));
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find("--steps"), std::string::npos) << r.output;
    EXPECT_FALSE(fs::exists(Path("x.hdf5")));
  }
  RunResult episodes = RunRtdiff("env rollout --env maze2d-umaze --episodes 0");
  EXPECT_EQ(episodes.exit_code, 2);
  EXPECT_NE(episodes.output.find("--episodes"), std::string::npos);
  RunResult noise = RunRtdiff(
      "dataset generate --env maze2d-umaze --steps 5 --action-noise -1 --out " + Path("x"));
  EXPECT_EQ(noise.exit_code, 2);
  EXPECT_NE(noise.output.find("--action-noise"), std::string::npos);
}

TEST_F(CliTest, MissingRequiredFlagAndUnknownFlagAreUsageErrors) {
  EXPECT_EQ(RunRtdiff("dataset generate --env maze2d-umaze").exit_code, 2);
  EXPECT_EQ(RunRtdiff("dataset generate --env maze2d-umaze --out x --bogus").exit_code, 2);
  EXPECT_EQ(RunRtdiff("dataset generate --env maze2d-umaze --steps ten --out x").exit_code, 2);
  EXPECT_EQ(RunRtdiff("").exit_code, 2);
}

TEST_F(CliTest, UnwritableOutputFailsBeforeWorkAndLeavesNoFile) {
  const std::string out = Path("missing_dir/out.hdf5");
  RunResult r = RunRtdiff("dataset generate --env maze2d-umaze --steps 100 --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(out), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  RunResult dir =
      RunRtdiff("dataset generate --env maze2d-umaze --steps 100 --out " + dir_.string());
  EXPECT_EQ(dir.exit_code, 1) << dir.output;
  EXPECT_NE(dir.output.find("is a directory"), std::string::npos);
}

TEST_F(CliTest, InspectOfABadFileFailsNamingTheFile) {
  const std::string bad = Path("not_hdf5.hdf5");
  {
    std::FILE* f = std::fopen(bad.c_str(), "w");
    std::fputs("hello", f);
    std::fclose(f);
  }
  RunResult r = RunRtdiff("dataset inspect " + bad);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(bad), std::string::npos) << r.output;
  RunResult missing = RunRtdiff("dataset inspect " + Path("nope.hdf5"));
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("nope.hdf5"), std::string::npos);
}

TEST_F(CliTest, RolloutJsonReportsScores) {
  RunResult r =
      RunRtdiff("env rollout --env maze2d-umaze --policy random --episodes 20 --seed 1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(r.output));
  for (const char* key : {"mean_return", "std_return", "normalized_score", "episodes"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["episodes"], 20);
  const double expected = 100.0 * (j["mean_return"].get<double>() - 23.85) / (161.86 - 23.85);
  EXPECT_NEAR(j["normalized_score"].get<double>(), expected, 1e-9);
  RunResult bad = RunRtdiff("env rollout --env maze2d-umaze --policy greedy");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("--policy"), std::string::npos);
}

}  // namespace
}  // namespace rtdiff
