// `rtdiff agent train` as a user runs it: real dataset files, a real run directory, real errors.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "common/data/d4rl_hdf5.h"
#include "tests/support/cli_runner.h"
#include "tests/support/probes.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class AgentCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::ScratchDir("agent_cli_test");
    const RunResult gen = RunRtdiff(
        "dataset generate --env maze2d-umaze --steps 5000 --seed 2 "
        "--action-noise 0.5 --out " +
        Path("umaze.hdf5"));
    ASSERT_EQ(gen.exit_code, 0) << gen.output;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string Path(const std::string& name) { return dir_->Path(name); }
  // A synthetic-looking file: the dataset's rows with next_observations, `obs_dim` columns.
  static std::string WriteSynthetic(const std::string& name, int64_t obs_dim, bool with_next) {
    Dataset d = *ReadD4rlFile(Path("umaze.hdf5"));
    Dataset s;
    const int64_t n = 1000;
    s.observations = FloatMatrix(n, obs_dim);
    s.actions = FloatMatrix(n, 2);
    if (with_next) s.next_observations = FloatMatrix(n, obs_dim);
    for (int64_t t = 0; t < n; ++t) {
      for (int64_t j = 0; j < obs_dim; ++j) {
        s.observations.at(t, j) = d.observations.at(t, j % 4);
        if (with_next) s.next_observations.at(t, j) = d.observations.at(t + 1, j % 4);
      }
      for (int j = 0; j < 2; ++j) s.actions.at(t, j) = d.actions.at(t, j);
    }
    s.rewards.assign(d.rewards.begin(), d.rewards.begin() + n);
    s.terminals.assign(static_cast<size_t>(n), 0);
    s.timeouts.assign(static_cast<size_t>(n), 0);
    const std::string path = Path(name);
    EXPECT_TRUE(WriteD4rlFile(path, s).ok());
    return path;
  }
  static std::string Small() { return " --hidden 32 --batch 64 --eval-episodes 2 "; }

  static testing::ScratchDir* dir_;
};

testing::ScratchDir* AgentCliTest::dir_ = nullptr;

TEST_F(AgentCliTest, TrainWritesTheCurveTheReportAndAJsonLastLine) {
  const std::string run = Path("run-iql");
  const RunResult r =
      RunRtdiff("agent train --algo iql --data " + Path("umaze.hdf5") + " --synthetic " +
                WriteSynthetic("aug.hdf5", 4, true) + " --synthetic-ratio 0.25 --steps 60 " +
                "--eval-every 25" + Small() + "--seed 4 --out " + run + " --plot --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(r.output));
  for (const char* key : {"final_score", "best_score", "updates_per_s"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_GT(j["updates_per_s"].get<double>(), 0);
  EXPECT_EQ(j["updates"], 60);
  EXPECT_EQ(j["synthetic_per_batch"], 16);  // round(64 · 0.25)
  EXPECT_EQ(j["synthetic_transitions"], 1000);
  ASSERT_EQ(j["curve"].size(), 3u);  // after 25, 50 and the last (60) updates
  EXPECT_EQ(j["curve"][2]["updates"], 60);
  EXPECT_EQ(j["final_score"], j["curve"][2]["normalized_score"]);
  EXPECT_GE(j["best_score"].get<double>(), j["final_score"].get<double>());
  EXPECT_EQ(nlohmann::json::parse(Slurp(run + "/report.json")), j);

  std::ifstream curve(run + "/curve.csv");
  std::string header, line;
  std::getline(curve, header);
  EXPECT_EQ(header,
            "updates,wall_seconds,normalized_score,normalized_stderr,mean_return,"
            "synthetic_transitions,critic_loss,actor_loss,mean_q");
  int rows = 0;
  while (std::getline(curve, line)) ++rows;
  EXPECT_EQ(rows, 3);
  const std::string png = Slurp(run + "/curve.png");
  ASSERT_GE(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
}

// A dataset rtdiff does not simulate (7-dim observations, no env_name) trains with --env none:
// the scores are null, the losses are recorded and the plot draws the critic loss.
TEST_F(AgentCliTest, EnvNoneTrainsAnUnsimulatedDatasetAndReportsLossesWithoutScores) {
  const std::string data = WriteSynthetic("seven.hdf5", 7, true);
  const RunResult refused = RunRtdiff("agent train --data " + data + " --steps 10" + Small() +
                                      "--out " + Path("run-refused"));
  EXPECT_EQ(refused.exit_code, 2) << refused.output;
  EXPECT_NE(refused.output.find("--env none"), std::string::npos) << refused.output;

  const std::string run = Path("run-none");
  const RunResult r = RunRtdiff("agent train --algo td3bc --env none --data " + data +
                                " --steps 40 --eval-every 20" + Small() + "--seed 3 --out " + run +
                                " --plot --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("not evaluated"), std::string::npos) << r.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(r.output));
  EXPECT_TRUE(j["final_score"].is_null());
  EXPECT_TRUE(j["best_score"].is_null());
  ASSERT_EQ(j["curve"].size(), 2u);
  for (const nlohmann::json& p : j["curve"]) {
    EXPECT_TRUE(p["normalized_score"].is_null());
    EXPECT_GT(p["critic_loss"].get<double>(), 0);
    EXPECT_NE(p["mean_q"].get<double>(), 0);
  }
  const std::string png = Slurp(run + "/curve.png");
  ASSERT_GE(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
}

TEST_F(AgentCliTest, SameSeedGivesTheSameRun) {
  auto run = [&](const std::string& name) {
    const RunResult r = RunRtdiff("agent train --algo td3bc --data " + Path("umaze.hdf5") +
                                  " --steps 30 --eval-every 30" + Small() + "--seed 1 --out " +
                                  Path(name) + " --json");
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return nlohmann::json::parse(LastLine(r.output))["curve"][0]["mean_return"];
  };
  EXPECT_EQ(run("a"), run("b"));
}

// A SynthER-style .npz (numpy's savez_compressed, five float32 keys, no timeouts) trains the
// same run as the HDF5 file holding the same transitions.
TEST_F(AgentCliTest, ASynthErNpzTrainsTheSameRunAsTheSameTransitionsInHdf5) {
  const std::string hdf5 = WriteSynthetic("same.hdf5", 4, true);
  const std::string npz = Path("same.npz");
  const std::string script =
      "import h5py, numpy as np\n"
      "f = h5py.File('" +
      hdf5 +
      "', 'r')\n"
      "np.savez_compressed('" +
      npz +
      "', **{k: f[k][()].astype(np.float32) for k in "
      "('observations', 'actions', 'rewards', 'next_observations', 'terminals')})\n";
  ASSERT_EQ(std::system(("/usr/bin/python3 -c \"" + script + "\"").c_str()), 0);
  auto run = [&](const std::string& synthetic, const std::string& name) {
    const RunResult r = RunRtdiff("agent train --algo td3bc --data " + Path("umaze.hdf5") +
                                  " --synthetic " + synthetic + " --steps 30 --eval-every 30" +
                                  Small() + "--seed 1 --out " + Path(name) + " --json");
    EXPECT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json j = nlohmann::json::parse(LastLine(r.output));
    EXPECT_EQ(j["synthetic_transitions"], 1000);
    return j["curve"][0]["mean_return"];
  };
  EXPECT_EQ(run(npz, "npz-run"), run(hdf5, "hdf5-run"));
}

TEST_F(AgentCliTest, AnUnknownAlgorithmIsAUsageErrorNamingTheFlag) {
  const RunResult r = RunRtdiff("agent train --algo sac --data " + Path("umaze.hdf5") + " --out " +
                                Path("bad-algo"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--algo"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("td3bc or iql"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(Path("bad-algo")));
}

TEST_F(AgentCliTest, SyntheticDimsThatDisagreeWithTheDataNameBothFiles) {
  const std::string bad = WriteSynthetic("wide.hdf5", 5, true);
  const RunResult r = RunRtdiff("agent train --data " + Path("umaze.hdf5") + " --synthetic " + bad +
                                " --steps 10 --out " + Path("bad-dims"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(bad + " has obs_dim 5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(Path("umaze.hdf5") + " has obs_dim 4"), std::string::npos) << r.output;
}

TEST_F(AgentCliTest, ASyntheticFileWithoutNextObservationsIsRefused) {
  const std::string bad = WriteSynthetic("no-next.hdf5", 4, false);
  const RunResult r = RunRtdiff("agent train --data " + Path("umaze.hdf5") + " --synthetic " + bad +
                                " --steps 10 --out " + Path("no-next"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("next_observations"), std::string::npos) << r.output;
}

TEST_F(AgentCliTest, AnUnreachableServerIsNamedAndFailsFast) {
  const std::string server = "127.0.0.1:" + std::to_string(testing::FreePort());
  const auto start = std::chrono::steady_clock::now();
  const RunResult r =
      RunRtdiff("agent train --data " + Path("umaze.hdf5") + " --server " + server +
                " --model maze --num-transitions 100 --steps 10 --out " + Path("no-server"));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("--server " + server), std::string::npos) << r.output;
  EXPECT_LT(seconds, 30.0);
}

TEST_F(AgentCliTest, StreamFlagsAreCheckedBeforeAnythingRuns) {
  const std::string data = Path("umaze.hdf5");
  RunResult r =
      RunRtdiff("agent train --data " + data + " --server 127.0.0.1:1 --out " + Path("x1"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--model"), std::string::npos) << r.output;
  r = RunRtdiff("agent train --data " + data +
                " --synthetic a.hdf5 --server 127.0.0.1:1 "
                "--model m --num-transitions 5 --out " +
                Path("x2"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunRtdiff("agent train --data " + data + " --synthetic-ratio 1.5 --out " + Path("x3"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--synthetic-ratio"), std::string::npos) << r.output;
}

TEST_F(AgentCliTest, AMissingDataFileIsNamed) {
  const RunResult r = RunRtdiff("agent train --data " + Path("nope.hdf5") + " --out " + Path("x"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(Path("nope.hdf5")), std::string::npos) << r.output;
}

}  // namespace
}  // namespace rtdiff
