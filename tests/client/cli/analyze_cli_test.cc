// End-to-end tests of `rtdiff analyze`: real `rtdiff dataset generate`, `train` and `synthesize`
// processes make the inputs, then the real binary analyses them.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>
#include <vector>

#include "common/data/d4rl_hdf5.h"
#include "common/data/npz_file.h"
#include "common/data/synthetic_file.h"
#include "common/env/env_reward.h"
#include "tests/support/cli_runner.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

using testing::LastLine;
using testing::RunResult;
using testing::RunRtdiff;

bool HasPngSignature(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::array<char, 8> head{};
  if (!in.read(head.data(), head.size())) return false;
  return std::string(head.data(), head.size()) == std::string("\x89PNG\r\n\x1a\n", 8);
}

// Files in `dir` whose name starts with `prefix`.
std::vector<std::string> FilesStartingWith(const fs::path& dir, const std::string& prefix) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) == 0) names.push_back(name);
  }
  return names;
}

class AnalyzeCliTest : public ::testing::Test {
 protected:
  // One dataset, two tiny models (Maze2D and an unknown env) and one synthetic file for all tests.
  static void SetUpTestSuite() {
    root_ = new testing::ScratchDir("analyze_cli_test");
    const std::string train_flags =
        " --width 32 --depth 1 --steps 50 --horizon 4 --ood-features raw --ood-clusters 8";
    const std::vector<std::string> steps = {
        "dataset generate --env maze2d-umaze --steps 20000 --seed 1 --action-noise 0.5 --out " +
            Data(),
        "train --data " + Data() + " --out " + Model() + train_flags,
        "train --data " + Data() + " --out " + UnknownEnvModel() + " --env point-2d" + train_flags,
        "synthesize --model " + Model() + " --steps 4 --num-transitions 200 --out " + Synthetic(),
    };
    for (const std::string& step : steps) {
      const RunResult run = RunRtdiff(step);
      setup_ok_ = run.exit_code == 0;
      if (!setup_ok_) {
        setup_log_ = "rtdiff " + step + " failed:\n" + run.output;
        return;
      }
    }
  }
  static void TearDownTestSuite() { delete root_; }
  void SetUp() override { ASSERT_TRUE(setup_ok_) << setup_log_; }

  static std::string Path(const std::string& name) { return root_->Path(name); }
  static std::string Data() { return Path("data.hdf5"); }
  static std::string Model() { return Path("model"); }
  static std::string UnknownEnvModel() { return Path("model_unknown_env"); }
  static std::string Synthetic() { return Path("aug.hdf5"); }
  static std::string Inputs() {
    return "--model " + Model() + " --data " + Data() + " --synthetic " + Synthetic();
  }

  static testing::ScratchDir* root_;
  static bool setup_ok_;
  static std::string setup_log_;
};

testing::ScratchDir* AnalyzeCliTest::root_ = nullptr;
bool AnalyzeCliTest::setup_ok_ = false;
std::string AnalyzeCliTest::setup_log_;

TEST_F(AnalyzeCliTest, JsonLastLineHasEveryKeyAndFractionsSumToOne) {
  const RunResult run = RunRtdiff("analyze --json " + Inputs());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(run.output));
  for (const char* key :
       {"transition_types", "ks_mean", "corr_similarity", "model_error_mean", "mean_length",
        "model_error_median", "model_error_normalized_mean", "real_model_error_mean", "ks_per_dim",
        "length_histogram", "states_beyond_dis_m", "mean_step_length", "real_mean_step_length",
        "step_length_ratio", "wall_penetration", "real_wall_penetration"}) {
    EXPECT_TRUE(j.contains(key)) << key << " missing from " << j.dump();
  }
  const nlohmann::json& t = j["transition_types"];
  ASSERT_TRUE(t.is_object()) << j.dump();
  double sum = 0;
  for (const char* key : {"in2in", "in2out", "out2in", "out2out"}) {
    ASSERT_TRUE(t[key].is_number()) << key;
    EXPECT_GE(t[key].get<double>(), 0.0) << key;
    sum += t[key].get<double>();
  }
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_EQ(j["synthetic_transitions"], 200);
  EXPECT_EQ(j["env_name"], "maze2d-umaze");
  EXPECT_GE(j["ks_mean"].get<double>(), 0.0);
  EXPECT_LE(j["ks_mean"].get<double>(), 1.0);
  EXPECT_GE(j["corr_similarity"].get<double>(), 0.0);
  EXPECT_LE(j["corr_similarity"].get<double>(), 1.0);
  EXPECT_GE(j["model_error_mean"].get<double>(), 0.0);
  EXPECT_LT(j["real_model_error_mean"].get<double>(), 3e-13);  // true MuJoCo steps (3e-14)
  EXPECT_NEAR(j["step_length_ratio"].get<double>(),
              j["mean_step_length"].get<double>() / j["real_mean_step_length"].get<double>(),
              1e-12);
  EXPECT_EQ(j["real_wall_penetration"].get<double>(), 0.0);
  EXPECT_EQ(j["ks_per_dim"].size(), 11u);
  // Every transition belongs to one trajectory of at most the horizon (4).
  const std::vector<int64_t> histogram = j["length_histogram"].get<std::vector<int64_t>>();
  ASSERT_LE(histogram.size(), 5u);
  int64_t transitions = 0, trajectories = 0;
  for (size_t l = 0; l < histogram.size(); ++l) {
    transitions += static_cast<int64_t>(l) * histogram[l];
    trajectories += histogram[l];
  }
  EXPECT_EQ(transitions, 200);
  EXPECT_EQ(j["trajectories"], trajectories);
  EXPECT_NEAR(j["mean_length"].get<double>(), 200.0 / trajectories, 1e-12);
}

TEST_F(AnalyzeCliTest, ReadableReportNamesEachPart) {
  const RunResult run = RunRtdiff("analyze " + Inputs());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* part :
       {"200 synthetic transitions", "fidelity: KS mean", "correlation similarity",
        "model error |T(s,a) - s'|^2 (MuJoCo "
        "maze2d-umaze",
        "dataset baseline",
        "transition types (in = d <= 1): "
        "In2In",
        "trajectory lengths: mean"}) {
    EXPECT_NE(run.output.find(part), std::string::npos) << part << " not in:\n" << run.output;
  }
}

TEST_F(AnalyzeCliTest, PlotWritesAPngAndNoTemporaryFiles) {
  const fs::path dir = root_->path() / "plot_ok";
  fs::create_directories(dir);
  const fs::path png = dir / "trajectories.png";
  const RunResult run = RunRtdiff("analyze --json --plot " + png.string() + " " + Inputs());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(HasPngSignature(png)) << png;
  EXPECT_GT(fs::file_size(png), 10000u);  // a drawn map, not an empty canvas
  EXPECT_EQ(FilesStartingWith(dir, "trajectories.png"),
            std::vector<std::string>{"trajectories.png"});
  EXPECT_EQ(nlohmann::json::parse(LastLine(run.output))["plot"], png.string());
}

TEST_F(AnalyzeCliTest, PlotWithoutMatplotlibExitsOneAndLeavesNoPng) {
  // A matplotlib package that fails to import shadows Debian's.
  const fs::path fake = root_->path() / "no_matplotlib";
  fs::create_directories(fake / "matplotlib");
  std::ofstream(fake / "matplotlib" / "__init__.py") << "raise ImportError('not installed')\n";
  const fs::path dir = root_->path() / "plot_fail";
  fs::create_directories(dir);
  const fs::path png = dir / "trajectories.png";
  const RunResult run =
      RunRtdiff("analyze --plot " + png.string() + " " + Inputs(), "PYTHONPATH=" + fake.string());
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("rtdiff: --plot: matplotlib is not available"), std::string::npos)
      << run.output;
  EXPECT_NE(run.output.find("python3-matplotlib"), std::string::npos) << run.output;
  EXPECT_TRUE(fs::is_empty(dir)) << "left behind: " << FilesStartingWith(dir, "").size();
}

TEST_F(AnalyzeCliTest, PlotScriptOverrideThatIsMissingExitsOneNamingIt) {
  const std::string missing = Path("nowhere/plot.py");
  const RunResult run = RunRtdiff("analyze --plot " + Path("p.png") + " " + Inputs(),
                                  "RTDIFF_PLOT_SCRIPT=" + missing);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("RTDIFF_PLOT_SCRIPT=" + missing), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(Path("p.png")));
}

TEST_F(AnalyzeCliTest, MissingFilesExitOneNamingTheFile) {
  const std::string missing = Path("missing.hdf5");
  struct Case {
    std::string flag, args;
  };
  const std::vector<Case> cases = {
      {"--model", "--model " + missing + " --data " + Data() + " --synthetic " + Synthetic()},
      {"--data", "--model " + Model() + " --data " + missing + " --synthetic " + Synthetic()},
      {"--synthetic", "--model " + Model() + " --data " + Data() + " --synthetic " + missing},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.flag);
    const RunResult run = RunRtdiff("analyze --json " + c.args);
    EXPECT_EQ(run.exit_code, 1) << run.output;
    EXPECT_NE(run.output.find("rtdiff: " + c.flag + ": " + missing), std::string::npos)
        << run.output;
  }
}

TEST_F(AnalyzeCliTest, DimsMismatchExitsOneNamingTheFile) {
  // A dataset and a synthetic file with obs_dim 3 against the model's 4.
  Dataset narrow;
  narrow.observations = FloatMatrix(10, 3);
  narrow.actions = FloatMatrix(10, 2);
  narrow.rewards.assign(10, 0.0f);
  narrow.terminals.assign(10, 0);
  narrow.timeouts.assign(10, 0);
  const std::string narrow_data = Path("narrow.hdf5");
  ASSERT_TRUE(WriteD4rlFile(narrow_data, narrow).ok());
  TransitionBatch narrow_batch;
  narrow_batch.observations = FloatMatrix(1, 3);
  narrow_batch.next_observations = FloatMatrix(1, 3);
  narrow_batch.actions = FloatMatrix(1, 2);
  narrow_batch.rewards = {0.0f};
  narrow_batch.terminals = {0};
  narrow_batch.timeouts = {1};
  narrow_batch.trajectories.push_back(TrajectoryRecord{0, 0, 0, 0, 1, 0, -1.0f});
  const std::string narrow_synthetic = Path("narrow_aug.hdf5");
  ASSERT_TRUE(WriteSyntheticFile(narrow_synthetic, "maze2d-umaze", narrow_batch).ok());

  struct Case {
    std::string expected, args;
  };
  const std::vector<Case> cases = {
      {"dims mismatch: --data " + narrow_data + " has obs_dim 3, the model " + Model() + " has 4",
       "--model " + Model() + " --data " + narrow_data + " --synthetic " + Synthetic()},
      {"dims mismatch: --synthetic " + narrow_synthetic + " has obs_dim 3, the model " + Model() +
           " has 4",
       "--model " + Model() + " --data " + Data() + " --synthetic " + narrow_synthetic},
  };
  for (const Case& c : cases) {
    const RunResult run = RunRtdiff("analyze " + c.args);
    EXPECT_EQ(run.exit_code, 1) << run.output;
    EXPECT_NE(run.output.find(c.expected), std::string::npos) << run.output;
  }
}

TEST_F(AnalyzeCliTest, UnknownEnvSkipsTheModelErrorWithANote) {
  const RunResult run = RunRtdiff("analyze --json --model " + UnknownEnvModel() + " --data " +
                                  Data() + " --synthetic " + Synthetic());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("note: unknown environment 'point-2d'"), std::string::npos)
      << run.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(run.output));
  EXPECT_TRUE(j["model_error_mean"].is_null());
  EXPECT_TRUE(j["transition_types"].is_object());  // the detector still scores the states
  EXPECT_TRUE(j["ks_mean"].is_number());
}

// `rtdiff synthesize --rewards env`: the same states and actions as the model's rewards, and every
// reward is the env's reward of the transition's s.
TEST_F(AnalyzeCliTest, SynthesizeWithEnvRewardsLabelsEachTransitionWithTheEnvsRewardOfS) {
  const std::string out = Path("aug_env_rewards.hdf5");
  const RunResult run = RunRtdiff("synthesize --model " + Model() +
                                  " --steps 4 --num-transitions 200 --rewards env --out " + out);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  auto model_rewards = ReadSyntheticFile(Synthetic());
  auto env_rewards = ReadSyntheticFile(out);
  ASSERT_TRUE(model_rewards.ok() && env_rewards.ok()) << env_rewards.status();
  EXPECT_EQ(env_rewards->observations.data, model_rewards->observations.data);
  EXPECT_EQ(env_rewards->actions.data, model_rewards->actions.data);
  const EnvReward reward = *EnvReward::ForEnv("maze2d-umaze");
  for (int64_t r = 0; r < env_rewards->size(); ++r) {
    const float* s = env_rewards->observations.row(r);
    ASSERT_EQ(env_rewards->rewards[r],
              static_cast<float>(reward(s, env_rewards->actions.row(r), s)))
        << r;
  }
}

// `rtdiff synthesize --out F.npz`: SynthER's layout holding the same transitions as the HDF5
// file of the same request.
TEST_F(AnalyzeCliTest, SynthesizeToAnNpzWritesTheSameTransitionsInSynthersLayout) {
  const std::string out = Path("aug.npz");
  const RunResult run =
      RunRtdiff("synthesize --model " + Model() + " --steps 4 --num-transitions 200 --out " + out);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  auto npz = ReadNpzDataset(out);
  auto hdf5 = ReadSyntheticFile(Synthetic());
  ASSERT_TRUE(npz.ok() && hdf5.ok()) << npz.status();
  EXPECT_EQ(npz->observations.data, hdf5->observations.data);
  EXPECT_EQ(npz->actions.data, hdf5->actions.data);
  EXPECT_EQ(npz->rewards, hdf5->rewards);
  EXPECT_EQ(npz->next_observations.data, hdf5->next_observations.data);
  EXPECT_EQ(npz->terminals, hdf5->terminals);
  EXPECT_EQ(npz->timeouts, hdf5->timeouts);
}

TEST_F(AnalyzeCliTest, BadRewardSourcesAndEncodingsAreRefusedNamingTheFlag) {
  RunResult run = RunRtdiff("synthesize --model " + Model() +
                            " --num-transitions 10 --rewards simulator --out " + Path("x.hdf5"));
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("--rewards"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("valid: model, env"), std::string::npos) << run.output;
  // A model of an environment without a known reward function.
  run = RunRtdiff("synthesize --model " + UnknownEnvModel() +
                  " --num-transitions 10 --rewards env --out " + Path("x.hdf5"));
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("rewards = env"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("point-2d"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(Path("x.hdf5")));
  for (const std::string& flags :
       {std::string("--state-encoding deltas"), std::string("--reward-weight 0"),
        std::string("--reward-weight 1.5")}) {
    run = RunRtdiff("train --data " + Data() + " --out " + Path("never") + " --steps 5 " + flags);
    EXPECT_EQ(run.exit_code, 2) << flags << ": " << run.output;
    EXPECT_NE(run.output.find(flags.substr(0, flags.find(' '))), std::string::npos) << run.output;
    EXPECT_FALSE(fs::exists(Path("never")));
  }
}

// `rtdiff dataset resimulate`: s' becomes MuJoCo's step, so the corrected file's model error is
// the simulator's own rounding, while (s, a) and the trajectories are kept.
TEST_F(AnalyzeCliTest, ResimulatedSyntheticFileHasNoModelErrorAndKeepsStatesAndActions) {
  const std::string out = Path("aug_sim.hdf5");
  RunResult run = RunRtdiff("dataset resimulate --synthetic " + Synthetic() + " --out " + out);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("diagnostic"), std::string::npos) << run.output;
  auto before = ReadSyntheticFile(Synthetic());
  auto after = ReadSyntheticFile(out);
  ASSERT_TRUE(before.ok() && after.ok()) << after.status();
  EXPECT_EQ(after->observations.data, before->observations.data);
  EXPECT_EQ(after->actions.data, before->actions.data);
  EXPECT_EQ(after->trajectories.size(), before->trajectories.size());
  EXPECT_NE(after->next_observations.data, before->next_observations.data);
  run =
      RunRtdiff("analyze --json --model " + Model() + " --data " + Data() + " --synthetic " + out);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const nlohmann::json j = nlohmann::json::parse(LastLine(run.output));
  EXPECT_LT(j["model_error_mean"].get<double>(), 3e-13);
}

TEST_F(AnalyzeCliTest, ResimulateRefusesUnknownEnvironmentsAndMissingFiles) {
  // A synthetic file of the unknown-env model names point-2d.
  const std::string unknown = Path("aug_unknown_env.hdf5");
  ASSERT_EQ(RunRtdiff("synthesize --model " + UnknownEnvModel() +
                      " --steps 4 --num-transitions 20 --out " + unknown)
                .exit_code,
            0);
  RunResult run =
      RunRtdiff("dataset resimulate --synthetic " + unknown + " --out " + Path("y.hdf5"));
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("--env"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("point-2d"), std::string::npos) << run.output;
  run =
      RunRtdiff("dataset resimulate --synthetic " + Path("nope.hdf5") + " --out " + Path("y.hdf5"));
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_NE(run.output.find("nope.hdf5"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(Path("y.hdf5")));
  // --env overrides what the file says.
  run = RunRtdiff("dataset resimulate --synthetic " + unknown + " --env maze2d-umaze --out " +
                  Path("y.hdf5"));
  EXPECT_EQ(run.exit_code, 0) << run.output;
}

}  // namespace
}  // namespace rtdiff
