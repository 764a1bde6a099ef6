#include "common/checkpoint/checkpoint.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "common/base/durable_file.h"
#include "common/base/sha256.h"
#include "tests/support/model_fixtures.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
}

json ReadJson(const fs::path& path) { return json::parse(ReadText(path)); }
void WriteJson(const fs::path& path, const json& j) { WriteText(path, j.dump(2)); }

TEST(Sha256Test, MatchesKnownVectors) {
  EXPECT_EQ(Sha256Hex(nullptr, 0),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc", 3),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Sha256Test, FileDigestStreamsAcrossChunksAndMatchesTheBufferDigest) {
  const testing::ScratchDir scratch("sha256");
  const fs::path path = scratch.path() / "bytes";
  std::string bytes(200000, '\0');  // spans several 64 KiB read chunks
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 131) % 251);
  WriteText(path, bytes);
  absl::StatusOr<std::string> digest = Sha256OfFile(path.string());
  ASSERT_TRUE(digest.ok()) << digest.status();
  EXPECT_EQ(*digest, Sha256Hex(bytes.data(), bytes.size()));
  WriteText(path, "abc");
  EXPECT_EQ(Sha256OfFile(path.string()).value_or(""),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  fs::remove(path);
  EXPECT_EQ(Sha256OfFile(path.string()).status().code(), absl::StatusCode::kNotFound);
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_.path();
    dir_ = (root_ / "ckpt").string();

    ModelSpec spec;
    spec.env_name = "maze2d-umaze";
    spec.layout = {Direction::kReverse, /*obs_dim=*/4, /*action_dim=*/2, /*horizon=*/4};
    spec.net.width = 32;
    spec.net.depth = 2;
    spec.edm.s_churn = 40.5;  // not the default, so the round trip is seen
    spec.edm.sampling_steps = 8;
    absl::StatusOr<std::unique_ptr<DiffusionModel>> model =
        DiffusionModel::Create(spec, testing::Maze2dNormalizerStats(), /*init_seed=*/11);
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = std::move(model).value();

    summary_.steps_requested = 300;
    summary_.steps_done = 200;
    summary_.partial = true;
    summary_.batch = 16;
    summary_.lr = 3e-4;
    summary_.seed = 0xFFFFFFFFFFFFFFF1ull;  // above INT64_MAX
    summary_.windows = 12;
    summary_.episodes_used = 2;
    summary_.episodes_skipped = 1;
    summary_.first_loss = 1.2345678901234567;
    summary_.final_loss = 1.0 / 3.0;
    summary_.seconds = 2.5;
    summary_.loss_log = {{100, 0.9, 2.9e-4}, {200, 1.0 / 3.0, 1e-10}};

    Dataset data;
    data.observations = FloatMatrix(20, 4);
    for (size_t i = 0; i < data.observations.data.size(); ++i) {
      data.observations.data[i] = 0.1f * static_cast<float>(i) - 3.3f;
    }
    data.actions = FloatMatrix(20, 2);
    data.rewards.assign(20, 0.0f);
    data.terminals.assign(20, 0);
    data.timeouts.assign(20, 0);
    data.terminals[9] = 1;
    data.timeouts[19] = 1;
    pool_ = BuildStatePool(data);
  }

  absl::Status Save(bool overwrite = false) {
    return SaveCheckpoint(dir_, *model_, summary_, pool_, overwrite);
  }
  fs::path File(const std::string& name) const { return fs::path(dir_) / name; }
  std::vector<std::string> RootEntries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(root_)) names.push_back(e.path().filename());
    return names;
  }

  FloatMatrix Conditions() const {
    FloatMatrix c(3, 4);
    std::memcpy(c.data.data(), pool_.states.data.data(), sizeof(float) * c.data.size());
    return c;
  }

  testing::ScratchDir scratch_{"checkpoint_test"};  // first: outlives what uses its files
  fs::path root_;
  std::string dir_;
  std::unique_ptr<DiffusionModel> model_;
  TrainSummary summary_;
  StatePool pool_;
};

TEST_F(CheckpointTest, BuildStatePoolKeepsEveryRowAndOnlyTerminalsAsTerminal) {
  EXPECT_EQ(pool_.states.rows, 20);
  EXPECT_EQ(pool_.states.cols, 4);
  ASSERT_EQ(pool_.terminal.size(), 20u);
  for (size_t i = 0; i < 20; ++i) EXPECT_EQ(pool_.terminal[i], i == 9 ? 1 : 0) << i;
}

TEST_F(CheckpointTest, LoadedModelSamplesBitIdenticallyAndRestoresEverything) {
  ASSERT_TRUE(Save().ok());
  absl::StatusOr<Checkpoint> ckpt = LoadCheckpoint(dir_);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();

  DiffusionModel::SampleOptions options;
  options.steps = 4;
  options.seed = 7;
  absl::StatusOr<FloatMatrix> before = model_->Sample(Conditions(), options);
  absl::StatusOr<FloatMatrix> after = ckpt->model->Sample(Conditions(), options);
  ASSERT_TRUE(before.ok()) << before.status();
  ASSERT_TRUE(after.ok()) << after.status();
  ASSERT_EQ(before->data.size(), after->data.size());
  EXPECT_EQ(
      std::memcmp(before->data.data(), after->data.data(), sizeof(float) * before->data.size()), 0);

  const ModelSpec& spec = ckpt->model->spec();
  EXPECT_EQ(spec.env_name, "maze2d-umaze");
  EXPECT_EQ(spec.layout.direction, Direction::kReverse);
  EXPECT_EQ(spec.layout.horizon, 4);
  EXPECT_EQ(spec.net.width, 32);
  EXPECT_EQ(spec.net.depth, 2);
  EXPECT_EQ(spec.edm.s_churn, 40.5);
  EXPECT_EQ(spec.edm.sampling_steps, 8);
  const NormalizerStats& stats = ckpt->model->normalizer().stats();
  EXPECT_EQ(stats.obs_std, testing::Maze2dNormalizerStats().obs_std);
  EXPECT_EQ(stats.action_mean, testing::Maze2dNormalizerStats().action_mean);
  EXPECT_EQ(stats.terminal_std, testing::Maze2dNormalizerStats().terminal_std);

  const TrainSummary& s = ckpt->summary;
  EXPECT_EQ(s.steps_requested, 300);
  EXPECT_EQ(s.steps_done, 200);
  EXPECT_TRUE(s.partial);
  EXPECT_EQ(s.seed, 0xFFFFFFFFFFFFFFF1ull);
  EXPECT_EQ(s.first_loss, summary_.first_loss);
  EXPECT_EQ(s.final_loss, summary_.final_loss);
  EXPECT_EQ(s.lr, summary_.lr);
  ASSERT_EQ(s.loss_log.size(), 2u);
  EXPECT_EQ(s.loss_log[1].step, 200);
  EXPECT_EQ(s.loss_log[1].loss, 1.0 / 3.0);
  EXPECT_EQ(s.loss_log[1].lr, 1e-10);

  EXPECT_EQ(ckpt->pool.states.data, pool_.states.data);
  EXPECT_EQ(ckpt->pool.terminal, pool_.terminal);
  EXPECT_EQ(ckpt->manifest_json, ReadText(File("manifest.json")));
  EXPECT_EQ(ckpt->dir, dir_);
}

TEST_F(CheckpointTest, ManifestRecordsSchemaDimsSettingsAndEveryFileDigest) {
  ASSERT_TRUE(Save().ok());
  const json m = ReadJson(File("manifest.json"));
  EXPECT_EQ(m["schema_version"], 2);
  EXPECT_EQ(m["encoding"], json({{"states", "increments"}, {"reward_weight", 1.0}}));
  EXPECT_EQ(m["normalizer"]["delta_std"].size(), 4u);
  EXPECT_EQ(m["format"], "rtdiff-checkpoint");
  EXPECT_EQ(m["env_name"], "maze2d-umaze");
  EXPECT_EQ(m["direction"], "reverse");
  EXPECT_EQ(m["horizon"], 4);
  EXPECT_EQ(m["obs_dim"], 4);
  EXPECT_EQ(m["action_dim"], 2);
  EXPECT_EQ(m["sample_dim"], 35);  // (L+1)·(ds+da+1)
  EXPECT_EQ(m["cond_dim"], 4);
  EXPECT_EQ(m["network"],
            json({{"width", 32}, {"depth", 2}, {"time_dim", 128}, {"fourier_dim", 16}}));
  for (const char* key : {"sigma_data", "p_mean", "p_std", "sigma_min", "sigma_max", "rho",
                          "s_churn", "s_tmin", "s_tmax", "s_noise", "sampling_steps"}) {
    EXPECT_TRUE(m["edm"].contains(key)) << key;
  }
  EXPECT_EQ(m["normalizer"]["obs_mean"].size(), 4u);
  EXPECT_EQ(m["normalizer"]["action_std"].size(), 2u);
  for (const char* key :
       {"steps_requested", "steps_done", "partial", "batch", "lr", "seed", "windows",
        "episodes_used", "episodes_skipped", "first_loss", "final_loss", "seconds"}) {
    EXPECT_TRUE(m["training"].contains(key)) << key;
  }
  EXPECT_EQ(m["state_pool"], json({{"rows", 20}, {"obs_dim", 4}}));
  ASSERT_EQ(m["files"].size(), 3u);
  for (const char* name : {"weights.pt", "state_pool.bin", "loss_log.csv"}) {
    EXPECT_EQ(m["files"][name]["sha256"], Sha256OfFile(File(name).string()).value_or("")) << name;
    EXPECT_EQ(m["files"][name]["bytes"].get<uintmax_t>(), fs::file_size(File(name))) << name;
  }
  EXPECT_EQ(fs::file_size(File("state_pool.bin")), 20u * (4 * 4 + 1));
  EXPECT_EQ(ReadText(File("loss_log.csv")),
            "step,loss,lr\n100,0.9,0.00029\n200,0.3333333333333333,1e-10\n");
  absl::StatusOr<std::string> verified = VerifyCheckpoint(dir_);
  ASSERT_TRUE(verified.ok()) << verified.status();
  EXPECT_EQ(*verified, ReadText(File("manifest.json")));
}

struct CorruptionCase {
  std::string name;
  std::function<void(const fs::path& dir)> corrupt;
  std::vector<std::string> message_has;  // every one must appear in the error
  bool verify_detects = true;            // false: only LoadCheckpoint (weights shapes) sees it
};

void EditManifest(const fs::path& dir, const std::function<void(json&)>& edit) {
  json m = ReadJson(dir / "manifest.json");
  edit(m);
  WriteJson(dir / "manifest.json", m);
}

TEST_F(CheckpointTest, SchemaOneCheckpointLoadsAsAbsoluteStatesAndSamplesAsBefore) {
  // A checkpoint as schema 1 wrote it: absolute states, reward weight 1, no encoding recorded.
  ModelSpec spec = model_->spec();
  spec.encoding = kLegacyWindowEncoding;
  NormalizerStats stats = testing::Maze2dNormalizerStats();
  stats.delta_mean.clear();
  stats.delta_std.clear();
  absl::StatusOr<std::unique_ptr<DiffusionModel>> legacy =
      DiffusionModel::Create(spec, stats, /*init_seed=*/11);
  ASSERT_TRUE(legacy.ok()) << legacy.status();
  ASSERT_TRUE(SaveCheckpoint(dir_, **legacy, summary_, pool_, /*overwrite=*/false).ok());
  EditManifest(dir_, [](json& m) {
    m["schema_version"] = 1;
    m.erase("encoding");
  });

  absl::StatusOr<Checkpoint> ckpt = LoadCheckpoint(dir_);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  EXPECT_EQ(ckpt->model->spec().encoding.states, StateEncoding::kAbsolute);
  EXPECT_EQ(ckpt->model->spec().encoding.reward_weight, 1.0);
  DiffusionModel::SampleOptions options;
  options.steps = 4;
  options.seed = 7;
  absl::StatusOr<FloatMatrix> before = (*legacy)->Sample(Conditions(), options);
  absl::StatusOr<FloatMatrix> after = ckpt->model->Sample(Conditions(), options);
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_EQ(before->data, after->data);
}

TEST_F(CheckpointTest, RefusesEveryCorruptionWithAOneLineErrorNamingTheFile) {
  const std::vector<CorruptionCase> cases = {
      {"truncated weights",
       [](const fs::path& d) {
         fs::resize_file(d / "weights.pt", fs::file_size(d / "weights.pt") / 2);
       },
       {"weights.pt: ", "bytes, manifest says", "truncated"}},
      {"flipped byte in the state pool",
       [](const fs::path& d) {
         std::string bytes = ReadText(d / "state_pool.bin");
         bytes[10] = static_cast<char>(bytes[10] ^ 0x01);
         WriteText(d / "state_pool.bin", bytes);
       },
       {"state_pool.bin: sha256 mismatch: manifest says ", ", file has "}},
      {"missing loss log",
       [](const fs::path& d) { fs::remove(d / "loss_log.csv"); },
       {"loss_log.csv: missing"}},
      {"missing manifest",
       [](const fs::path& d) { fs::remove(d / "manifest.json"); },
       {"manifest.json: missing"}},
      {"manifest not JSON",
       [](const fs::path& d) { WriteText(d / "manifest.json", "{\"schema_version\": 1,"); },
       {"manifest.json: not valid JSON"}},
      {"unknown schema version",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["schema_version"] = 7; }); },
       {"manifest.json: schema_version 7 is not supported; this build reads 1 to 2"}},
      {"unknown state encoding",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) { m["encoding"]["states"] = "relative"; });
       },
       {"manifest.json: field 'encoding.states': unknown state encoding 'relative'"}},
      {"no encoding in a schema-2 manifest",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m.erase("encoding"); }); },
       {"manifest.json: field 'encoding.states' is missing"}},
      {"reward weight out of range",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) { m["encoding"]["reward_weight"] = 0.0; });
       },
       {"manifest.json: reward_weight must be in (0, 1], got 0"}},
      {"increments without their statistics",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) { m["normalizer"].erase("delta_std"); });
       },
       {"manifest.json: field 'normalizer.delta_std' is missing"}},
      {"increment checkpoint relabelled schema 1 (read as absolute: the other kind)",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["schema_version"] = 1; }); },
       {"manifest.json: field 'encoding' is not part of schema_version 1"}},
      {"not an rtdiff manifest",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["format"] = "safetensors"; }); },
       {"manifest.json: format is 'safetensors'"}},
      {"missing field",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["network"].erase("depth"); }); },
       {"manifest.json: field 'network.depth' is missing"}},
      {"mistyped field",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["network"]["width"] = "wide"; }); },
       {"manifest.json: field 'network.width' must be an integer"}},
      {"width edited to disagree with the weights",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["network"]["width"] = 16; }); },
       {"weights.pt: ", "shape"},
       /*verify_detects=*/false},
      {"sample_dim inconsistent with the layout",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["sample_dim"] = 36; }); },
       {"manifest.json: sample_dim 36 disagrees with direction reverse, horizon 4, obs_dim 4 and "
        "action_dim 2, which give 35"}},
      {"state pool rows disagree with its size",
       [](const fs::path& d) { EditManifest(d, [](json& m) { m["state_pool"]["rows"] = 19; }); },
       {"state_pool.bin: ", "rows·(4·obs_dim+1) = 323"}},
      {"normaliser statistics of the wrong length",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) { m["normalizer"]["obs_std"] = {1.0, 1.0, 1.0}; });
       },
       {"manifest.json: ", "obs_std", "expected 4"}},
      {"listed file missing",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) {
           m["files"]["ood_detector.pt"] = {{"sha256", std::string(64, '0')}, {"bytes", 10}};
         });
       },
       {"ood_detector.pt: missing (listed in manifest.json)"}},
      {"listed file outside the directory",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) {
           m["files"]["../x"] = {{"sha256", std::string(64, '0')}, {"bytes", 10}};
         });
       },
       {"manifest.json: files lists '../x'", "not a plain file name"}},
      {"required file not listed",
       [](const fs::path& d) {
         EditManifest(d, [](json& m) { m["files"].erase("loss_log.csv"); });
       },
       {"manifest.json: files has no entry for 'loss_log.csv'"}},
  };
  for (const CorruptionCase& c : cases) {
    SCOPED_TRACE(c.name);
    fs::remove_all(dir_);
    ASSERT_TRUE(Save().ok());
    c.corrupt(dir_);
    absl::StatusOr<Checkpoint> loaded = LoadCheckpoint(dir_);
    ASSERT_FALSE(loaded.ok());
    EXPECT_EQ(loaded.status().code(), absl::StatusCode::kFailedPrecondition) << loaded.status();
    const std::string message(loaded.status().message());
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
    EXPECT_NE(message.find(dir_), std::string::npos) << message;
    for (const std::string& part : c.message_has) {
      EXPECT_NE(message.find(part), std::string::npos) << "'" << part << "' not in: " << message;
    }
    absl::StatusOr<std::string> verified = VerifyCheckpoint(dir_);
    EXPECT_EQ(verified.ok(), !c.verify_detects) << verified.status();
    if (c.verify_detects) {
      EXPECT_EQ(verified.status(), loaded.status());
    }
  }
}

TEST_F(CheckpointTest, MissingDirectoryIsNotFound) {
  const absl::Status status = LoadCheckpoint(dir_).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(status.message().find(dir_), absl::string_view::npos) << status;
  EXPECT_EQ(VerifyCheckpoint(dir_).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(CheckpointTest, VerifiesFilesAddedToTheManifestByName) {
  ASSERT_TRUE(Save().ok());
  WriteText(File("ood_detector.pt"), "detector bytes");
  EditManifest(dir_, [](json& m) {
    m["files"]["ood_detector.pt"] = {{"sha256", Sha256Hex("detector bytes", 14)}, {"bytes", 14}};
  });
  ASSERT_TRUE(LoadCheckpoint(dir_).ok());
  WriteText(File("ood_detector.pt"), "detector bytez");
  const absl::Status status = VerifyCheckpoint(dir_).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("ood_detector.pt: sha256 mismatch: manifest says " +
                                  Sha256Hex("detector bytes", 14) + ", file has " +
                                  Sha256Hex("detector bytez", 14)),
            absl::string_view::npos)
      << status;
}

TEST_F(CheckpointTest, ExistingDirectoryWithoutOverwriteIsAlreadyExistsAndUntouched) {
  ASSERT_TRUE(Save().ok());
  const std::string manifest = ReadText(File("manifest.json"));
  summary_.steps_done = 250;
  const absl::Status status = Save(/*overwrite=*/false);
  EXPECT_EQ(status.code(), absl::StatusCode::kAlreadyExists);
  EXPECT_NE(status.message().find(dir_), absl::string_view::npos) << status;
  EXPECT_NE(status.message().find("option `overwrite`"), absl::string_view::npos) << status;
  EXPECT_EQ(ReadText(File("manifest.json")), manifest);
  EXPECT_EQ(RootEntries(), std::vector<std::string>{"ckpt"});
}

TEST_F(CheckpointTest, OverwriteReplacesTheCheckpointAndLeavesNoTemporaries) {
  ASSERT_TRUE(Save().ok());
  WriteText(File("stale.txt"), "from the old checkpoint");
  summary_.steps_done = 250;
  summary_.loss_log.push_back({250, 0.25, 0.0});
  const absl::Status status = Save(/*overwrite=*/true);
  ASSERT_TRUE(status.ok()) << status;
  absl::StatusOr<Checkpoint> ckpt = LoadCheckpoint(dir_);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  EXPECT_EQ(ckpt->summary.steps_done, 250);
  EXPECT_EQ(ckpt->summary.loss_log.size(), 3u);
  EXPECT_FALSE(fs::exists(File("stale.txt")));
  EXPECT_EQ(RootEntries(), std::vector<std::string>{"ckpt"});
}

TEST_F(CheckpointTest, OverwriteRefusesToReplaceADirectoryThatIsNotACheckpoint) {
  fs::create_directories(dir_);
  WriteText(File("notes.txt"), "precious");
  const absl::Status status = Save(/*overwrite=*/true);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(status.message().find("not a checkpoint"), absl::string_view::npos) << status;
  EXPECT_EQ(ReadText(File("notes.txt")), "precious");
}

TEST_F(CheckpointTest, CreatesMissingParentsAndAcceptsATrailingSlash) {
  dir_ = (root_ / "repo" / "umaze" / "3").string() + "/";
  ASSERT_TRUE(Save().ok());
  EXPECT_TRUE(LoadCheckpoint(dir_).ok());
  EXPECT_TRUE(LoadCheckpoint((root_ / "repo" / "umaze" / "3").string()).ok());
  EXPECT_EQ(RootEntries(), std::vector<std::string>{"repo"});
}

TEST_F(CheckpointTest, FailedSaveLeavesNothingBehind) {
  dir_ = (root_ / "repo" / "ckpt").string();
  pool_.states = FloatMatrix(20, 3);  // the model's obs_dim is 4
  const absl::Status status = Save();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("obs_dim"), absl::string_view::npos) << status;
  EXPECT_TRUE(RootEntries().empty());
}

// Fails exactly one step of a save (the `fail_at`-th call, from 0, of one kind) and counts every
// call, so a test can walk through every step a save takes.
class FailingFileOps : public FileOps {
 public:
  enum class Kind { kWrite, kSync, kRename };
  FailingFileOps(Kind kind, int fail_at) : kind_(kind), fail_at_(fail_at) {}

  absl::Status WriteFile(const std::string& path, const std::string& bytes) const override {
    if (Fails(Kind::kWrite)) return absl::InternalError(path + ": injected write failure");
    return FileOps::WriteFile(path, bytes);
  }
  absl::Status Sync(const std::string& path, bool directory) const override {
    if (Fails(Kind::kSync)) return absl::InternalError(path + ": injected fsync failure");
    return FileOps::Sync(path, directory);
  }
  std::error_code Rename(const std::string& from, const std::string& to) const override {
    if (Fails(Kind::kRename)) return std::make_error_code(std::errc::io_error);
    return FileOps::Rename(from, to);
  }
  int calls(Kind kind) const { return counts_[static_cast<int>(kind)]; }

 private:
  bool Fails(Kind kind) const {
    const int call = counts_[static_cast<int>(kind)]++;
    return kind == kind_ && call == fail_at_;
  }
  Kind kind_;
  int fail_at_;
  mutable int counts_[3] = {0, 0, 0};
};

using Kind = FailingFileOps::Kind;
constexpr Kind kKinds[] = {Kind::kWrite, Kind::kSync, Kind::kRename};

std::map<std::string, std::string> DirectoryBytes(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::directory_iterator(dir)) files[e.path().filename()] = ReadText(e.path());
  return files;
}

TEST_F(CheckpointTest, EveryFailedStepOfANewSaveLeavesNothingBehind) {
  dir_ = (root_ / "repo" / "umaze" / "ckpt").string();
  const FailingFileOps counter(Kind::kWrite, /*fail_at=*/-1);
  ASSERT_TRUE(SaveCheckpoint(dir_, *model_, summary_, pool_, false, {}, counter).ok());
  fs::remove_all(root_ / "repo");
  // Three files written, weights + temp dir + parent synced, one rename: the walk below covers
  // each of them, and would miss a step the writer stops routing through FileOps.
  EXPECT_EQ(counter.calls(Kind::kWrite), 3);
  EXPECT_EQ(counter.calls(Kind::kSync), 3);
  EXPECT_EQ(counter.calls(Kind::kRename), 1);

  for (const Kind kind : kKinds) {
    for (int i = 0; i < counter.calls(kind); ++i) {
      SCOPED_TRACE(::testing::Message() << "kind " << static_cast<int>(kind) << " call " << i);
      const FailingFileOps ops(kind, i);
      const absl::Status status = SaveCheckpoint(dir_, *model_, summary_, pool_, false, {}, ops);
      if (kind == Kind::kSync && i == counter.calls(kind) - 1) {
        // The parent's fsync after the rename: the checkpoint is in place, nothing to undo.
        EXPECT_TRUE(status.ok()) << status;
        EXPECT_TRUE(LoadCheckpoint(dir_).ok());
        fs::remove_all(root_ / "repo");
        continue;
      }
      EXPECT_FALSE(status.ok());
      EXPECT_NE(status.message().find(root_.string()), absl::string_view::npos) << status;
      EXPECT_TRUE(RootEntries().empty()) << "left behind: " << RootEntries().front();
    }
  }
}

TEST_F(CheckpointTest, EveryFailedStepOfAnOverwriteKeepsTheOldCheckpointByteForByte) {
  ASSERT_TRUE(Save().ok());
  const std::map<std::string, std::string> before = DirectoryBytes(dir_);
  summary_.steps_done = 250;  // so the new checkpoint's manifest differs from the old one's
  const FailingFileOps counter(Kind::kWrite, /*fail_at=*/-1);
  ASSERT_TRUE(SaveCheckpoint(dir_, *model_, summary_, pool_, true, {}, counter).ok());
  ASSERT_NE(DirectoryBytes(dir_), before);
  EXPECT_EQ(counter.calls(Kind::kRename), 2);  // the old one aside, the new one into place

  for (const Kind kind : kKinds) {
    for (int i = 0; i < counter.calls(kind); ++i) {
      SCOPED_TRACE(::testing::Message() << "kind " << static_cast<int>(kind) << " call " << i);
      fs::remove_all(root_);
      fs::create_directories(root_);
      summary_.steps_done = 200;
      ASSERT_TRUE(Save().ok());
      summary_.steps_done = 250;
      const FailingFileOps ops(kind, i);
      const absl::Status status = SaveCheckpoint(dir_, *model_, summary_, pool_, true, {}, ops);
      EXPECT_EQ(RootEntries(), std::vector<std::string>{"ckpt"});
      if (kind == Kind::kSync && i == counter.calls(kind) - 1) {
        EXPECT_TRUE(status.ok()) << status;
        EXPECT_EQ(LoadCheckpoint(dir_).value().summary.steps_done, 250);
        continue;
      }
      EXPECT_FALSE(status.ok());
      EXPECT_EQ(DirectoryBytes(dir_), before);
      EXPECT_TRUE(LoadCheckpoint(dir_).ok());
    }
  }
}

TEST_F(CheckpointTest, WhenTheOldCheckpointCannotBePutBackTheErrorSaysWhereItIs) {
  ASSERT_TRUE(Save().ok());
  const std::map<std::string, std::string> before = DirectoryBytes(dir_);
  // Renames: 0 moves the old one aside (succeeds), 1 moves the new one in, 2 moves the old one
  // back. Failing 1 and 2 needs both to fail: fail from call 1 on.
  class FailAfterFirstRename : public FileOps {
    std::error_code Rename(const std::string& from, const std::string& to) const override {
      if (renames_++ >= 1) return std::make_error_code(std::errc::io_error);
      return FileOps::Rename(from, to);
    }
    mutable int renames_ = 0;
  } ops;
  const absl::Status status = SaveCheckpoint(dir_, *model_, summary_, pool_, true, {}, ops);
  ASSERT_FALSE(status.ok());
  const size_t at = status.message().find("the old checkpoint is at ");
  ASSERT_NE(at, absl::string_view::npos) << status;
  const std::string old(status.message().substr(at + std::strlen("the old checkpoint is at ")));
  const std::string old_dir = old.substr(0, old.find(':'));
  EXPECT_EQ(DirectoryBytes(old_dir), before) << status;
  EXPECT_FALSE(fs::exists(dir_));
}

TEST_F(CheckpointTest, NonFiniteTrainingLossesRoundTrip) {
  summary_.final_loss = std::nan("");
  summary_.loss_log.push_back({300, std::nan(""), 0.0});
  ASSERT_TRUE(Save().ok());
  absl::StatusOr<Checkpoint> ckpt = LoadCheckpoint(dir_);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  EXPECT_TRUE(std::isnan(ckpt->summary.final_loss));
  ASSERT_EQ(ckpt->summary.loss_log.size(), 3u);
  EXPECT_TRUE(std::isnan(ckpt->summary.loss_log[2].loss));
}

TEST_F(CheckpointTest, UnconditionalTransitionModelRoundTrips) {
  ModelSpec spec = model_->spec();
  spec.layout = {Direction::kTransition, 4, 2, 0};
  absl::StatusOr<std::unique_ptr<DiffusionModel>> model =
      DiffusionModel::Create(spec, testing::Maze2dNormalizerStats(), 5);
  ASSERT_TRUE(model.ok()) << model.status();
  ASSERT_TRUE(SaveCheckpoint(dir_, **model, summary_, pool_, false).ok());
  absl::StatusOr<Checkpoint> ckpt = LoadCheckpoint(dir_);
  ASSERT_TRUE(ckpt.ok()) << ckpt.status();
  EXPECT_EQ(ReadJson(File("manifest.json"))["cond_dim"], 0);
  DiffusionModel::SampleOptions options;
  options.steps = 4;
  options.seed = 3;
  const FloatMatrix none(5, 0);
  absl::StatusOr<FloatMatrix> before = (*model)->Sample(none, options);
  absl::StatusOr<FloatMatrix> after = ckpt->model->Sample(none, options);
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_EQ(before->data, after->data);
}

}  // namespace
}  // namespace rtdiff
