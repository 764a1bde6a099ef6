// Minari datasets: files written by h5py exactly as Minari 0.5.3 writes them
// (tests/support/minari_writer.py) read back as the arrays the mapping of minari_dataset.h says;
// rtdiff's own output is read by h5py with Minari's layout; D4RL → Minari → D4RL is lossless;
// every refusal names the file and key.
#include "common/data/minari_dataset.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/data/d4rl_hdf5.h"
#include "common/data/dataset_file.h"
#include "common/data/npz_file.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

struct CommandResult {
  int exit_code = -1;
  std::string output;
};

CommandResult RunShell(const std::string& command) {
  CommandResult r;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), pipe)) > 0) r.output.append(buf, n);
  const int status = ::pclose(pipe);
  r.exit_code = (status != -1 && WIFEXITED(status)) ? WEXITSTATUS(status) : -1;
  return r;
}

const std::string kWriter = std::string(RTDIFF_SOURCE_DIR) + "/tests/support/minari_writer.py";

// A D4RL-shaped dataset: 5 episodes (terminal, timeout, timeout, terminal, unfinished), every
// optional key, next_observations consistent inside episodes.
Dataset SampleDataset(bool with_next) {
  const int64_t n = 23;
  Dataset d;
  d.observations = FloatMatrix(n, 3);
  d.actions = FloatMatrix(n, 2);
  d.goals = FloatMatrix(n, 2);
  d.qpos = FloatMatrix(n, 2);
  d.qvel = FloatMatrix(n, 1);
  d.rewards.resize(n);
  d.action_log_probs.resize(n);
  d.terminals.assign(n, 0);
  d.timeouts.assign(n, 0);
  for (int64_t t = 0; t < n; ++t) {
    for (int c = 0; c < 3; ++c) d.observations.at(t, c) = std::sin(0.37f * t + c) * 3.1f;
    for (int c = 0; c < 2; ++c) {
      d.actions.at(t, c) = std::cos(0.21f * t - c);
      d.goals.at(t, c) = 0.5f * c + t / 7;
      d.qpos.at(t, c) = d.observations.at(t, c);
    }
    d.qvel.at(t, 0) = -0.1f * t;
    d.rewards[t] = 0.125f * t - 1;
    d.action_log_probs[t] = -1.5f - 0.01f * t;
  }
  d.terminals[4] = 1;
  d.timeouts[9] = 1;
  d.timeouts[10] = 1;  // a one-step episode
  d.terminals[17] = 1;
  if (with_next) {
    d.next_observations = FloatMatrix(n, 3);
    for (int64_t t = 0; t < n; ++t) {
      const bool end = d.terminals[t] || d.timeouts[t] || t + 1 == n;
      for (int c = 0; c < 3; ++c) {
        d.next_observations.at(t, c) = end ? 100.0f + t + c : d.observations.at(t + 1, c);
      }
    }
  }
  d.env_name = "hopper";
  d.level = "medium";
  d.behavior_return = 1234.5;
  d.behavior_normalized_score = 40.25;
  return d;
}

void ExpectSameDataset(const Dataset& a, const Dataset& b) {
  EXPECT_EQ(a.observations.rows, b.observations.rows);
  EXPECT_EQ(a.observations.cols, b.observations.cols);
  EXPECT_EQ(a.observations.data, b.observations.data);
  EXPECT_EQ(a.actions.cols, b.actions.cols);
  EXPECT_EQ(a.actions.data, b.actions.data);
  EXPECT_EQ(a.rewards, b.rewards);
  EXPECT_EQ(a.terminals, b.terminals);
  EXPECT_EQ(a.timeouts, b.timeouts);
  EXPECT_EQ(a.next_observations.cols, b.next_observations.cols);
  EXPECT_EQ(a.next_observations.data, b.next_observations.data);
  EXPECT_EQ(a.goals.cols, b.goals.cols);
  EXPECT_EQ(a.goals.data, b.goals.data);
  EXPECT_EQ(a.qpos.data, b.qpos.data);
  EXPECT_EQ(a.qvel.data, b.qvel.data);
  EXPECT_EQ(a.action_log_probs, b.action_log_probs);
  EXPECT_EQ(a.env_name, b.env_name);
  EXPECT_EQ(a.level, b.level);
  EXPECT_EQ(std::isnan(a.behavior_return), std::isnan(b.behavior_return));
  if (!std::isnan(a.behavior_return)) {
    EXPECT_EQ(a.behavior_return, b.behavior_return);
  }
  if (!std::isnan(a.behavior_normalized_score)) {
    EXPECT_EQ(a.behavior_normalized_score, b.behavior_normalized_score);
  }
}

class MinariDatasetTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = scratch_.path(); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  MinariWriteOptions Options(const std::string& id = "rtdiff/test/sample-v0") const {
    MinariWriteOptions o;
    o.dataset_id = id;
    o.action_low = -1;
    o.action_high = 1;
    o.ref_min_score = -20.5;
    o.ref_max_score = 3234.3;
    return o;
  }

  // Writes a fixture with tests/support/minari_writer.py; returns its output.
  std::string Fixture(const std::string& name, const std::string& args) {
    const CommandResult r = RunShell("/usr/bin/python3 " + kWriter + " " + Path(name) + " " + args);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return r.output;
  }

  testing::ScratchDir scratch_{"minari_test"};  // first: outlives what uses its files
  fs::path dir_;
};

TEST_F(MinariDatasetTest, D4rlToMinariToD4rlIsLosslessWithAndWithoutNextObservations) {
  for (const bool with_next : {true, false}) {
    SCOPED_TRACE(with_next ? "with next_observations" : "without next_observations");
    const Dataset d = SampleDataset(with_next);
    const std::string hdf5 = Path(with_next ? "a.hdf5" : "b.hdf5");
    const std::string minari = Path(with_next ? "a-min" : "b-min");
    ASSERT_TRUE(WriteD4rlFile(hdf5, d).ok());
    absl::StatusOr<Dataset> from_file = ReadD4rlFile(hdf5);
    ASSERT_TRUE(from_file.ok()) << from_file.status();
    ASSERT_TRUE(WriteMinariDataset(minari, *from_file, Options()).ok());
    MinariInfo info;
    absl::StatusOr<Dataset> back = ReadMinariDataset(minari, &info);
    ASSERT_TRUE(back.ok()) << back.status();
    ExpectSameDataset(*from_file, *back);
    EXPECT_EQ(info.final_observation_repeated, !with_next);
    EXPECT_EQ(info.total_episodes, 5);
    EXPECT_EQ(info.dataset_id, "rtdiff/test/sample-v0");
    EXPECT_EQ(info.ref_max_score, 3234.3);
    // ... and back to a D4RL file with the same bytes of every array.
    const std::string again = Path(with_next ? "a2.hdf5" : "b2.hdf5");
    ASSERT_TRUE(WriteD4rlFile(again, *back).ok());
    ExpectSameDataset(*from_file, *ReadD4rlFile(again));
  }
}

TEST_F(MinariDatasetTest, OurOutputIsMinarisLayoutAsH5pyReadsIt) {
  ASSERT_TRUE(WriteMinariDataset(Path("out"), SampleDataset(true), Options()).ok());
  const std::string script = R"PY(
import json, sys, h5py, numpy as np
d = sys.argv[1] + "/data/"
m = json.load(open(d + "metadata.json"))
assert m["minari_version"] == "0.5.3" and m["data_format"] == "hdf5", m
assert (m["total_episodes"], m["total_steps"]) == (5, 23), m
assert m["dataset_id"] == "rtdiff/test/sample-v0"
obs = json.loads(m["observation_space"]); act = json.loads(m["action_space"])
assert obs["type"] == "Box" and obs["shape"] == [3] and obs["low"] == [-np.inf] * 3, obs
assert act["low"] == [-1.0, -1.0] and act["high"] == [1.0, 1.0] and act["dtype"] == "float32"
assert m["ref_min_score"] == -20.5 and m["ref_max_score"] == 3234.3
f = h5py.File(d + "main_data.hdf5", "r")
assert len(f.attrs) == 0 and sorted(f.keys()) == ["episode_%d" % i for i in range(5)]
lengths = []
for i in range(5):
    e = f["episode_%d" % i]
    t = int(e.attrs["total_steps"]); lengths.append(t)
    assert int(e.attrs["id"]) == i
    assert e["observations"].shape == (t + 1, 3) and e["actions"].shape == (t, 2)
    assert e["rewards"].shape == (t,) and e["terminations"].dtype == np.bool_
    assert e["truncations"].dtype == np.bool_ and e["infos/goal"].shape == (t, 2)
    for k in ("observations", "actions", "rewards", "terminations"):
        assert e[k].chunks is None and e[k].compression is None  # contiguous, uncompressed
    assert e["terminations"][-1] or e["truncations"][-1] or i == 4
assert lengths == [5, 5, 1, 7, 5], lengths
e0 = f["episode_0"]
assert e0["observations"][-1].tolist() == [104.0, 105.0, 106.0]  # the recorded final one
print("ok")
)PY";
  std::ofstream(Path("check.py")) << script;
  const CommandResult r = RunShell("/usr/bin/python3 " + Path("check.py") + " " + Path("out"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output, "ok\n");
}

// Every kind of space the fixture writer covers reads back as its --expect arrays.
TEST_F(MinariDatasetTest, FilesWrittenAsMinariWritesThemReadBackEqual) {
  for (const std::string kind : {"box", "pointmaze", "dict", "tuple", "discrete"}) {
    SCOPED_TRACE(kind);
    const std::string dir = kind + "-v0";
    Fixture(dir, "--kind " + kind + " --episodes 5 --infos collector --expect " +
                     Path(kind + ".expect.hdf5"));
    MinariInfo info;
    absl::StatusOr<Dataset> got = ReadMinariDataset(Path(dir), &info);
    ASSERT_TRUE(got.ok()) << got.status();
    absl::StatusOr<Dataset> want = ReadD4rlFile(Path(kind + ".expect.hdf5"));
    ASSERT_TRUE(want.ok()) << want.status();
    EXPECT_EQ(got->observations.cols, want->observations.cols);
    EXPECT_EQ(got->observations.data, want->observations.data);
    EXPECT_EQ(got->next_observations.data, want->next_observations.data);
    EXPECT_EQ(got->actions.cols, want->actions.cols);
    EXPECT_EQ(got->actions.data, want->actions.data);
    EXPECT_EQ(got->rewards, want->rewards);
    EXPECT_EQ(got->terminals, want->terminals);
    EXPECT_EQ(got->timeouts, want->timeouts);
    EXPECT_EQ(got->goals.data, want->goals.data);
    EXPECT_EQ(got->qpos.data, want->qpos.data);
    EXPECT_EQ(got->qvel.data, want->qvel.data);
    EXPECT_EQ(info.observation_layout, kind == "pointmaze" ? "pointmaze"
                                       : kind == "box" || kind == "discrete"
                                           ? "box"
                                           : "flattened dict/tuple");
  }
}

TEST_F(MinariDatasetTest, MalformedDatasetsAreRefusedNamingTheFileAndKey) {
  struct Case {
    const char* defect;
    const char* file;     // the file the message starts with
    const char* mention;  // what else it must say
  };
  const Case cases[] = {
      {"no-metadata", "metadata.json", "missing"},
      {"layout-0.4", "metadata.json", "Minari 0.4"},
      {"version", "metadata.json", "minari_version' is '0.6.0'"},
      {"t-plus-one", "main_data.hdf5", "episode_1/observations has"},
      {"ragged", "main_data.hdf5", "episode_1/rewards has"},
      {"missing-key", "main_data.hdf5", "episode_1/actions is missing"},
      {"missing-episode", "main_data.hdf5", "is missing"},
      {"nonfinite", "main_data.hdf5", "episode_1/rewards holds a non-finite value"},
      {"string-dtype", "main_data.hdf5", "episode_1/rewards has type string"},
      {"bad-json", "metadata.json", "not a JSON object"},
      {"data-format", "metadata.json", "data_format"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.defect);
    const std::string dir = std::string(c.defect) + "-v0";
    Fixture(dir, std::string("--kind box --episodes 3 --defect ") + c.defect);
    absl::StatusOr<Dataset> got = ReadMinariDataset(Path(dir));
    ASSERT_FALSE(got.ok());
    const std::string message(got.status().message());
    EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument) << message;
    EXPECT_EQ(message.rfind(Path(dir + "/data/" + c.file), 0), 0u) << message;
    EXPECT_NE(message.find(c.mention), std::string::npos) << message;
  }
}

TEST_F(MinariDatasetTest, TheReadBudgetIsCheckedBeforeAllocating) {
  ASSERT_TRUE(WriteMinariDataset(Path("d"), SampleDataset(true), Options()).ok());
  absl::StatusOr<Dataset> got = ReadMinariDataset(Path("d"), nullptr, /*max_bytes=*/512);
  ASSERT_EQ(got.status().code(), absl::StatusCode::kResourceExhausted) << got.status();
  EXPECT_NE(got.status().message().find("total_steps"), std::string::npos);
}

TEST_F(MinariDatasetTest, WritingRefusesWhatMinariCannotHoldAndLeavesOthersFilesAlone) {
  Dataset d = SampleDataset(true);
  d.next_observations.at(2, 1) += 1.0f;  // inside episode 0: no longer observations row 3
  absl::Status s = WriteMinariDataset(Path("bad"), d, Options());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("next_observations row 2 differs from observations row 3"),
            std::string::npos)
      << s;
  EXPECT_FALSE(fs::exists(Path("bad")));

  fs::create_directories(Path("mine"));
  std::ofstream(Path("mine/notes.txt")) << "keep me";
  s = WriteMinariDataset(Path("mine"), SampleDataset(true), Options());
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("holds more than a Minari dataset"), std::string::npos) << s;
  EXPECT_TRUE(fs::exists(Path("mine/notes.txt")));

  s = WriteMinariDataset(Path("x"), SampleDataset(true), Options("../escape"));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;

  // An existing Minari dataset is replaced as a whole.
  ASSERT_TRUE(WriteMinariDataset(Path("ds"), SampleDataset(true), Options()).ok());
  Dataset smaller = SampleDataset(false);
  smaller.env_name = "walker2d";
  ASSERT_TRUE(WriteMinariDataset(Path("ds"), smaller, Options()).ok());
  EXPECT_EQ(ReadMinariDataset(Path("ds"))->env_name, "walker2d");
  // ... but not when a user keeps something beside it.
  std::ofstream(Path("ds/README")) << "mine";
  s = WriteMinariDataset(Path("ds"), SampleDataset(true), Options());
  EXPECT_NE(s.message().find("holds more than a Minari dataset"), std::string::npos) << s;
  EXPECT_TRUE(fs::exists(Path("ds/README")));
  EXPECT_EQ(ReadMinariDataset(Path("ds"))->env_name, "walker2d");
  for (const auto& entry : fs::directory_iterator(dir_)) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp."), std::string::npos);
    EXPECT_EQ(entry.path().filename().string().find(".old."), std::string::npos);
  }
}

TEST_F(MinariDatasetTest, SyntheticTrajectoriesBecomeEpisodesWithTheirRecords) {
  Dataset d = SampleDataset(true);
  MinariWriteOptions o = Options();
  for (const EpisodeRange& e : SplitEpisodes(d)) {
    TrajectoryRecord r;
    r.job = static_cast<int64_t>(o.trajectories.size());
    r.job_seed = ~uint64_t{0} - r.job;  // past INT64_MAX: stored as its bit pattern
    r.state_index = 3;
    r.noise_index = 7;
    r.length = e.length();
    r.cut_distance = r.job == 1 ? 1.75f : -1.0f;
    o.trajectories.push_back(r);
  }
  ASSERT_TRUE(WriteMinariDataset(Path("syn"), d, o).ok());
  const std::string script =
      "import h5py\n"
      "e = h5py.File('" +
      Path("syn/data/main_data.hdf5") +
      "', 'r')['episode_1']\n"
      "print(int(e.attrs['rtdiff_job']), int(e.attrs['rtdiff_seed']), "
      "int(e.attrs['rtdiff_noise_index']), float(e.attrs['rtdiff_cut_distance']))\n";
  std::ofstream(Path("attrs.py")) << script;
  const CommandResult r = RunShell("/usr/bin/python3 " + Path("attrs.py"));
  EXPECT_EQ(r.output, "1 -2 7 1.75\n");

  // The records come back from the episodes, and analyze's reader takes the directory.
  MinariInfo info;
  ASSERT_TRUE(ReadMinariDataset(Path("syn"), &info).ok());
  ASSERT_EQ(info.trajectories.size(), o.trajectories.size());
  int64_t first = 0;
  for (size_t i = 0; i < o.trajectories.size(); ++i) {
    const TrajectoryRecord &want = o.trajectories[i], &got = info.trajectories[i];
    EXPECT_EQ(got.job, want.job);
    EXPECT_EQ(got.job_seed, want.job_seed);
    EXPECT_EQ(got.state_index, want.state_index);
    EXPECT_EQ(got.noise_index, want.noise_index);
    EXPECT_EQ(got.length, want.length);
    EXPECT_EQ(got.first_transition, first);
    EXPECT_EQ(got.cut_distance, want.cut_distance);
    first += want.length;
  }
  absl::StatusOr<TransitionBatch> batch = ReadSyntheticTransitions(Path("syn"));
  ASSERT_TRUE(batch.ok()) << batch.status();
  EXPECT_EQ(batch->size(), d.size());
  EXPECT_EQ(batch->next_observations.data, d.next_observations.data);
  EXPECT_EQ(batch->trajectories.size(), o.trajectories.size());
  // An ordinary dataset has no records.
  ASSERT_TRUE(WriteMinariDataset(Path("plain"), d, Options()).ok());
  MinariInfo plain;
  ASSERT_TRUE(ReadMinariDataset(Path("plain"), &plain).ok());
  EXPECT_TRUE(plain.trajectories.empty());
  // Without next observations there are no transitions to analyze.
  ASSERT_TRUE(WriteMinariDataset(Path("no-next"), SampleDataset(false), Options()).ok());
  const absl::Status no_next = ReadSyntheticTransitions(Path("no-next")).status();
  EXPECT_NE(no_next.message().find("final observations were repeated"), std::string::npos)
      << no_next;

  // A record the exact-N cut left empty has no episode and is skipped.
  TrajectoryRecord empty;
  empty.length = 0;
  o.trajectories.insert(o.trajectories.begin() + 2, empty);
  EXPECT_TRUE(WriteMinariDataset(Path("syn1"), d, o).ok());
  o.trajectories.erase(o.trajectories.begin() + 2);
  o.trajectories.pop_back();
  const absl::Status s = WriteMinariDataset(Path("syn2"), d, o);
  EXPECT_NE(s.message().find("4 trajectory records for 5 episodes"), std::string::npos) << s;
}

TEST_F(MinariDatasetTest, DatasetIdsAreFoundUnderMinariDatasetsPath) {
  const std::string root = Path("root");
  ASSERT_TRUE(
      WriteMinariDataset(root + "/mujoco/hopper/medium-v0", SampleDataset(true), Options()).ok());
  ::setenv("MINARI_DATASETS_PATH", root.c_str(), 1);
  absl::StatusOr<DatasetLocation> where = LocateDataset("mujoco/hopper/medium-v0");
  ASSERT_TRUE(where.ok()) << where.status();
  EXPECT_EQ(where->format, DatasetFormat::kMinari);
  EXPECT_TRUE(ReadDataset("mujoco/hopper/medium-v0").ok());
  EXPECT_EQ(DefaultMinariDatasetId(root + "/rtdiff/aug"), "rtdiff/aug-v0");

  absl::StatusOr<Dataset> missing = ReadDataset("mujoco/hopper/expert-v0");
  ASSERT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("MINARI_DATASETS_PATH=" + root), std::string::npos)
      << missing.status();
  ::unsetenv("MINARI_DATASETS_PATH");

  // The path picks the format: .npz, any other file (D4RL HDF5), a directory (Minari).
  ASSERT_TRUE(WriteNpzDataset(Path("s.npz"), SampleDataset(true)).ok());
  EXPECT_EQ(LocateDataset(Path("s.npz"))->format, DatasetFormat::kNpz);
  ASSERT_TRUE(WriteD4rlFile(Path("s.data"), SampleDataset(true)).ok());
  EXPECT_EQ(LocateDataset(Path("s.data"))->format, DatasetFormat::kD4rl);
  EXPECT_EQ(LocateDataset(Path("nothing.hdf5")).status().code(), absl::StatusCode::kNotFound);
  fs::create_directories(Path("plain"));
  EXPECT_NE(LocateDataset(Path("plain")).status().message().find("not a Minari dataset"),
            std::string::npos);
}

}  // namespace
}  // namespace rtdiff
