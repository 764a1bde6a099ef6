// End-to-end tests of datasets a user brings, through the real `rtdiff` binary: a
// hopper-shaped dataset rtdiff does not simulate (11-dim observations, 3-dim actions, no
// env_name) goes D4RL → Minari, trains, synthesizes to a Minari dataset, is analyzed from it and
// comes back to D4RL unchanged; `dataset convert` refuses what it cannot do, naming the path.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/data/d4rl_hdf5.h"
#include "common/data/dataset_file.h"
#include "tests/support/cli_runner.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

constexpr int64_t kObsDim = 11, kActionDim = 3;

// 3000 rows in 200-step episodes, one ending early at a terminal; observations a smooth walk so
// that windows have structure; next_observations when `with_next`.
Dataset HopperShaped(bool with_next) {
  const int64_t n = 3000;
  Dataset d;
  d.observations = FloatMatrix(n, kObsDim);
  d.actions = FloatMatrix(n, kActionDim);
  d.rewards.resize(n);
  d.terminals.assign(n, 0);
  d.timeouts.assign(n, 0);
  for (int64_t t = 0; t < n; ++t) {
    for (int64_t c = 0; c < kObsDim; ++c) {
      d.observations.at(t, c) = static_cast<float>(std::sin(0.01 * t * (c + 1)) + 0.1 * c);
    }
    for (int64_t c = 0; c < kActionDim; ++c) {
      d.actions.at(t, c) = static_cast<float>(std::cos(0.37 * t + c));
    }
    d.rewards[t] = static_cast<float>(std::sin(0.05 * t));
    if (t % 200 == 199) d.timeouts[t] = 1;
  }
  d.timeouts[449] = 0;
  d.terminals[450] = 1;
  if (with_next) {
    d.next_observations = FloatMatrix(n, kObsDim);
    for (int64_t t = 0; t < n; ++t) {
      const bool end = d.terminals[t] || d.timeouts[t] || t + 1 == n;
      for (int64_t c = 0; c < kObsDim; ++c) {
        d.next_observations.at(t, c) =
            end ? d.observations.at(t, c) + 0.5f : d.observations.at(t + 1, c);
      }
    }
  }
  return d;
}

class DatasetCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new testing::ScratchDir("dataset_cli_test");
    setup_ok_ = WriteD4rlFile(Path("hopper.hdf5"), HopperShaped(false)).ok();
  }
  static void TearDownTestSuite() { delete root_; }
  void SetUp() override { ASSERT_TRUE(setup_ok_); }

  static std::string Path(const std::string& name) { return root_->Path(name); }

  static testing::ScratchDir* root_;
  static bool setup_ok_;
};

testing::ScratchDir* DatasetCliTest::root_ = nullptr;
bool DatasetCliTest::setup_ok_ = false;

TEST_F(DatasetCliTest, AnUnsimulatedShapeGoesThroughMinariTrainSynthesizeAnalyzeAndBack) {
  const std::string minari = Path("hopper-minari");
  RunResult r = RunRtdiff("dataset convert " + Path("hopper.hdf5") + " " + minari);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("3000 steps in 16 episodes"), std::string::npos) << r.output;

  r = RunRtdiff("train --data " + minari + " --out " + Path("model") +
                " --width 32 --depth 1 --steps 30 --horizon 4 --ood-features raw --ood-clusters 8");
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const std::string synthetic = Path("synthetic-minari");
  r = RunRtdiff("synthesize --model " + Path("model") + " --steps 4 --num-transitions 150 --out " +
                synthetic + " --format minari --dataset-id rtdiff/hopper-shaped/synthetic-v0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  MinariInfo info;
  absl::StatusOr<Dataset> written = ReadDataset(synthetic, &info);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_EQ(written->size(), 150);
  EXPECT_EQ(written->obs_dim(), kObsDim);
  EXPECT_EQ(written->action_dim(), kActionDim);
  EXPECT_EQ(info.dataset_id, "rtdiff/hopper-shaped/synthetic-v0");
  EXPECT_EQ(static_cast<int64_t>(info.trajectories.size()), info.total_episodes);

  // analyze reads the Minari directory, its episodes as the trajectories.
  r = RunRtdiff("analyze --json --model " + Path("model") + " --data " + minari + " --synthetic " +
                synthetic);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(r.output));
  EXPECT_EQ(j["synthetic_transitions"].get<int64_t>(), 150);
  EXPECT_EQ(j["trajectories"].get<int64_t>(), info.total_episodes);
  EXPECT_EQ(j["ks_per_dim"].size(), static_cast<size_t>(2 * kObsDim + kActionDim + 1));

  // Minari → D4RL gives the original arrays back.
  r = RunRtdiff("dataset convert " + minari + " " + Path("back.hdf5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  absl::StatusOr<Dataset> back = ReadD4rlFile(Path("back.hdf5"));
  ASSERT_TRUE(back.ok()) << back.status();
  const Dataset original = HopperShaped(false);
  EXPECT_EQ(back->observations.data, original.observations.data);
  EXPECT_EQ(back->actions.data, original.actions.data);
  EXPECT_EQ(back->rewards, original.rewards);
  EXPECT_EQ(back->terminals, original.terminals);
  EXPECT_EQ(back->timeouts, original.timeouts);
  EXPECT_TRUE(back->next_observations.empty());
}

TEST_F(DatasetCliTest, ConvertRefusesWhatItCannotDoNamingThePath) {
  struct Case {
    std::string args;
    int exit_code;
    std::string message;
  };
  fs::create_directories(Path("empty-dir"));
  fs::create_directories(Path("occupied"));
  std::ofstream(Path("occupied/keep.txt")) << "mine";
  Dataset named = HopperShaped(true);
  named.env_name = "my-robot-v1";
  ASSERT_TRUE(WriteD4rlFile(Path("named.hdf5"), named).ok());
  const std::vector<Case> cases = {
      {"dataset convert " + Path("empty-dir") + " " + Path("o1.hdf5"), 1,
       Path("empty-dir") + ": is a directory but not a Minari dataset"},
      {"dataset convert no-such/dataset-v0 " + Path("o2.hdf5"), 1,
       "not a Minari dataset id either: looked for " + Path("minari-root") +
           "/no-such/dataset-v0/data"},
      {"dataset convert " + Path("hopper.hdf5") + " " + Path("o3.npz"), 1,
       Path("hopper.hdf5") + " has no next_observations, which SynthER's .npz layout requires"},
      {"dataset convert " + Path("named.hdf5") + " " + Path("o4.npz"), 1, "--lossy"},
      {"dataset convert " + Path("hopper.hdf5") + " " + Path("o5") + " --format parquet", 2,
       "--format: unknown format 'parquet'"},
      {"dataset convert " + Path("hopper.hdf5") + " " + Path("occupied"), 1,
       Path("occupied") + ": exists and holds more than a Minari dataset"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    const RunResult r = RunRtdiff(c.args, "MINARI_DATASETS_PATH=" + Path("minari-root"));
    EXPECT_EQ(r.exit_code, c.exit_code) << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << r.output;
  }
  for (const char* name : {"o1.hdf5", "o2.hdf5", "o3.npz", "o4.npz", "o5"}) {
    EXPECT_FALSE(fs::exists(Path(name))) << name;
  }
  EXPECT_EQ(std::vector<fs::path>(fs::directory_iterator(Path("occupied")), {}),
            std::vector<fs::path>{Path("occupied/keep.txt")});

  // With --lossy the npz is written without env_name.
  const RunResult lossy =
      RunRtdiff("dataset convert " + Path("named.hdf5") + " " + Path("o4.npz") + " --lossy");
  ASSERT_EQ(lossy.exit_code, 0) << lossy.output;
  absl::StatusOr<Dataset> npz = ReadDataset(Path("o4.npz"));
  ASSERT_TRUE(npz.ok()) << npz.status();
  EXPECT_EQ(npz->next_observations.data, named.next_observations.data);
  EXPECT_TRUE(npz->env_name.empty());
}

}  // namespace
}  // namespace rtdiff
