#include "server/model_repository.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "common/base/sha256.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff::server {
namespace {

namespace fs = std::filesystem;
using ::rtdiff::testing::MakeTinyCheckpoint;
using ::rtdiff::testing::ScratchDir;
using ::rtdiff::testing::TinyCheckpointOptions;

class ModelRepositoryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scratch_ = std::make_unique<ScratchDir>("server_repo");
    root_ = scratch_->path().string();
  }

  std::string Add(const std::string& name, const std::string& version,
                  TinyCheckpointOptions options = {}) {
    const std::string dir = (fs::path(root_) / name / version).string();
    options.env_name = "test-env";
    const absl::StatusOr<std::string> made = MakeTinyCheckpoint(dir, options);
    EXPECT_TRUE(made.ok()) << made.status();
    return dir;
  }

  std::unique_ptr<ModelRepository> Open(ModelRepositoryOptions options = {}) {
    auto repo = ModelRepository::Open(root_, std::move(options));
    EXPECT_TRUE(repo.ok()) << repo.status();
    return repo.ok() ? std::move(repo).value() : nullptr;
  }

  std::unique_ptr<ScratchDir> scratch_;
  std::string root_;
};

TEST(VersionLessTest, NumericVersionsCompareNumericallyAndRankAboveOthers) {
  struct Case {
    const char* older;
    const char* newer;
  };
  for (const Case& c : {Case{"9", "10"}, Case{"2", "11"}, Case{"007", "8"}, Case{"01", "1"},
                        Case{"a", "b"}, Case{"v10", "v9"}, Case{"2024-01-05", "2024-02-01"},
                        Case{"zzz", "1"}, Case{"latest", "0"}}) {
    EXPECT_TRUE(VersionLess(c.older, c.newer)) << c.older << " < " << c.newer;
    EXPECT_FALSE(VersionLess(c.newer, c.older)) << c.newer << " !< " << c.older;
  }
  EXPECT_FALSE(VersionLess("5", "5"));
}

TEST_F(ModelRepositoryTest, ResolvesANameToItsLatestVersionComparedNumerically) {
  Add("maze", "2");
  Add("maze", "10");
  Add("maze", "9");
  auto repo = Open();
  auto entry = repo->Resolve("maze");
  ASSERT_TRUE(entry.ok()) << entry.status();
  EXPECT_EQ((*entry)->info.version(), "10");
  EXPECT_EQ((*entry)->qualified_name(), "maze@10");
  auto exact = repo->Resolve("maze@9");
  ASSERT_TRUE(exact.ok()) << exact.status();
  EXPECT_EQ((*exact)->info.version(), "9");
  EXPECT_EQ(repo->size(), 3);
  ASSERT_EQ(repo->List().size(), 3u);
  EXPECT_EQ(repo->List()[0].version(), "2");  // oldest first
  EXPECT_EQ(repo->List()[2].version(), "10");
}

TEST_F(ModelRepositoryTest, UnknownModelIsNotFoundNamingIt) {
  Add("maze", "1");
  auto repo = Open();
  auto missing = repo->Resolve("nope");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("'nope'"), std::string::npos) << missing.status();
  // Only the model asked for: not the others, not the repository's path.
  EXPECT_EQ(missing.status().message(), "model 'nope' not found");
  auto version = repo->Resolve("maze@7");
  EXPECT_EQ(version.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(version.status().message().find("maze@7"), std::string::npos) << version.status();
}

TEST_F(ModelRepositoryTest, MalformedNameIsInvalidArgument) {
  auto repo = Open();
  for (const char* bad : {"", "@1", "maze@", "maze@1@2"}) {
    EXPECT_EQ(repo->Resolve(bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
}

TEST_F(ModelRepositoryTest, CorruptCheckpointIsSkippedWithTheReasonLogged) {
  Add("maze", "1");
  const std::string corrupt = Add("maze", "2");
  std::ofstream(fs::path(corrupt) / "weights.pt", std::ios::binary | std::ios::app) << "garbage";

  std::ostringstream log;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(log);
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("test", sink));
  auto repo = Open();
  spdlog::set_default_logger(previous);

  EXPECT_NE(log.str().find("skipping " + corrupt), std::string::npos) << log.str();
  EXPECT_NE(log.str().find("weights.pt"), std::string::npos) << log.str();
  ASSERT_EQ(repo->skipped().size(), 1u);
  EXPECT_EQ(repo->skipped()[0].dir, corrupt);
  EXPECT_EQ(repo->size(), 1);

  auto latest = repo->Resolve("maze");  // the newest valid version
  ASSERT_TRUE(latest.ok()) << latest.status();
  EXPECT_EQ((*latest)->info.version(), "1");
  auto asked = repo->Resolve("maze@2");  // asked for by name: the reason, not "not found"
  EXPECT_EQ(asked.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(asked.status().message().find("maze@2/weights.pt"), std::string::npos)
      << asked.status();
  EXPECT_EQ(asked.status().message().find(root_), std::string::npos) << asked.status();
}

TEST_F(ModelRepositoryTest, InfoDescribesTheCheckpointAndItsDigestIsTheManifestSha256) {
  TinyCheckpointOptions options;
  options.obs_dim = 3;
  options.action_dim = 2;
  options.horizon = 5;
  options.with_ood_file = true;
  const std::string dir = Add("walker", "1", options);
  Add("plain", "1");
  auto repo = Open();
  auto entry = repo->Resolve("walker");
  ASSERT_TRUE(entry.ok()) << entry.status();
  const v1::ModelInfo& info = (*entry)->info;
  EXPECT_EQ(info.name(), "walker");
  EXPECT_EQ(info.env_name(), "test-env");
  EXPECT_EQ(info.direction(), "reverse");
  EXPECT_EQ(info.horizon(), 5);
  EXPECT_EQ(info.obs_dim(), 3);
  EXPECT_EQ(info.action_dim(), 2);
  EXPECT_TRUE(info.has_ood_detector());
  EXPECT_FALSE((*repo->Resolve("plain"))->info.has_ood_detector());
  EXPECT_EQ(info.digest(), Sha256OfFile((fs::path(dir) / "manifest.json").string()).value());
  EXPECT_EQ(Sha256Hex(info.manifest_json().data(), info.manifest_json().size()), info.digest());
  auto by_digest = repo->FindByDigest(info.digest());
  ASSERT_TRUE(by_digest.ok()) << by_digest.status();
  EXPECT_EQ(by_digest->get(), entry->get());
  EXPECT_EQ(repo->FindByDigest(std::string(64, '0')).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(ModelRepositoryTest, FilesListTheManifestFirstThenEveryListedFileWithItsDigest) {
  TinyCheckpointOptions options;
  options.with_ood_file = true;
  const std::string dir = Add("maze", "1", options);
  auto repo = Open();
  const ModelEntry& entry = **repo->Resolve("maze@1");
  ASSERT_EQ(entry.files.size(), 5u);
  EXPECT_EQ(entry.files[0].name, "manifest.json");
  EXPECT_EQ(entry.files[0].sha256, "");
  std::vector<std::string> names;
  for (size_t i = 1; i < entry.files.size(); ++i) {
    const CheckpointFile& f = entry.files[i];
    names.push_back(f.name);
    EXPECT_EQ(f.path, (fs::path(dir) / f.name).string());
    EXPECT_EQ(f.bytes, static_cast<int64_t>(fs::file_size(f.path))) << f.name;
    EXPECT_EQ(f.sha256, Sha256OfFile(f.path).value()) << f.name;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"loss_log.csv", "ood_detector.bin", "state_pool.bin",
                                             "weights.pt"}));
}

TEST_F(ModelRepositoryTest, IgnoresHiddenDirectoriesAndPicksUpNewVersionsOnRescan) {
  Add("maze", "1");
  Add("maze", ".tmp-2");  // SaveCheckpoint's temporary sibling
  absl::Mutex mu;
  std::vector<int64_t> counts;  // guarded by mu: the background scanner appends
  ModelRepositoryOptions options;
  options.min_rescan_interval = absl::ZeroDuration();
  options.on_model_count_changed = [&](int64_t n) {
    absl::MutexLock lock(&mu);
    counts.push_back(n);
  };
  auto repo = Open(options);
  EXPECT_EQ(repo->size(), 1);
  EXPECT_TRUE(repo->skipped().empty());

  Add("maze", "2");
  // A lookup never scans: the unknown version is NOT_FOUND at once and a scan is requested,
  // which the background scanner runs.
  EXPECT_EQ(repo->Resolve("maze@2").status().code(), absl::StatusCode::kNotFound);
  bool found = false;
  for (int i = 0; i < 200 && !found; ++i) {  // up to 10 s
    found = repo->Resolve("maze@2").ok();
    if (!found) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(found) << "the background scan did not pick up maze@2";
  EXPECT_EQ((*repo->Resolve("maze"))->info.version(), "2");

  fs::remove_all(fs::path(root_) / "maze");
  ASSERT_TRUE(repo->Rescan().ok());
  EXPECT_EQ(repo->size(), 0);
  absl::MutexLock lock(&mu);
  EXPECT_EQ(counts, (std::vector<int64_t>{1, 2, 0}));
}

TEST_F(ModelRepositoryTest, MissingRootIsNotFound) {
  auto repo = ModelRepository::Open((fs::path(root_) / "absent").string());
  EXPECT_EQ(repo.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(repo.status().message().find("absent"), std::string::npos);
  std::ofstream(fs::path(root_) / "file") << "x";
  EXPECT_EQ(ModelRepository::Open((fs::path(root_) / "file").string()).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace rtdiff::server
