#include "worker/checkpoint_cache.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "common/checkpoint/checkpoint.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/scratch_dir.h"
#include "tests/worker/fake_coordinator.h"
#include "worker/coordinator_session.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using testing::FakeCoordinator;
using testing::FakeServer;

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

void FlipByte(const fs::path& path) {
  std::string bytes = ReadBytes(path);
  bytes[bytes.size() / 2] ^= 0x01;
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

SynthesisOptions NoOodOptions() {
  SynthesisOptions options;
  options.ood_truncation = false;
  options.states_per_job = 2;
  options.noises_per_state = 2;
  return options;
}

class CheckpointCacheTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = scratch_.path();
    source_dir_ = (root_ / "served").string();
    absl::StatusOr<std::string> digest = testing::MakeTinyCheckpoint(source_dir_);
    ASSERT_TRUE(digest.ok()) << digest.status();
    digest_ = *digest;
    coordinator_.AddCheckpoint(digest_, source_dir_);
    server_ = std::make_unique<FakeServer>(&coordinator_);
    ASSERT_GT(server_->port(), 0);
    channel_ = MakeCoordinatorChannel(server_->address());
    auto metrics = WorkerMetrics::Create("");
    ASSERT_TRUE(metrics.ok());
    metrics_ = std::move(metrics).value();
  }
  void TearDown() override { server_.reset(); }

  std::unique_ptr<CheckpointCache> NewCache() {
    CheckpointCache::Options options;
    options.cache_dir = (root_ / "cache").string();
    options.metrics = metrics_.get();
    auto cache = CheckpointCache::Create(options, channel_);
    EXPECT_TRUE(cache.ok()) << cache.status();
    return cache.ok() ? std::move(cache).value() : nullptr;
  }

  std::vector<std::string> CacheEntries() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(root_ / "cache")) {
      names.push_back(e.path().filename());
    }
    return names;
  }

  bool MetricHas(const std::string& line) const {
    return metrics_->TextSnapshot().find(line) != std::string::npos;
  }

  testing::ScratchDir scratch_{"checkpoint_cache_test"};  // first: outlives what uses its files
  fs::path root_;
  std::string source_dir_, digest_;
  FakeCoordinator coordinator_;
  std::unique_ptr<FakeServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<WorkerMetrics> metrics_;
};

TEST_F(CheckpointCacheTest, FetchVerifiesAndCachesUnderTheDigest) {
  auto cache = NewCache();
  absl::StatusOr<std::shared_ptr<const Synthesizer>> synthesizer =
      cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_TRUE(synthesizer.ok()) << synthesizer.status();
  EXPECT_EQ((*synthesizer)->model().spec().net.width, 16);
  EXPECT_EQ(coordinator_.fetches(), 1);
  // The cached copy is byte-identical to the served one, and no temp directory is left.
  EXPECT_EQ(CacheEntries(), std::vector<std::string>{digest_});
  for (const auto& e : fs::directory_iterator(source_dir_)) {
    EXPECT_EQ(ReadBytes(e.path()),
              ReadBytes(fs::path(cache->PathFor(digest_)) / e.path().filename()))
        << e.path().filename();
  }
  EXPECT_TRUE(VerifyCheckpoint(cache->PathFor(digest_)).ok());
  EXPECT_TRUE(MetricHas("rtdiff_worker_checkpoint_fetches_total{result=\"fetched\"} 1"));
}

TEST_F(CheckpointCacheTest, SecondUseHitsTheCacheInMemoryAndAcrossRestarts) {
  auto cache = NewCache();
  auto first = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_TRUE(first.ok()) << first.status();
  auto again = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(first->get(), again->get());  // one shared, immutable synthesizer per options
  SynthesisOptions other = NoOodOptions();
  other.sampling_steps = 3;
  auto with_other_options = cache->GetSynthesizer("tiny@1", digest_, other);
  ASSERT_TRUE(with_other_options.ok());
  EXPECT_NE(first->get(), with_other_options->get());
  EXPECT_EQ(&(*first)->model(), &(*with_other_options)->model());  // one loaded model
  EXPECT_EQ(coordinator_.fetches(), 1);

  cache.reset();  // a restarted worker finds the copy on disk
  auto restarted = NewCache();
  auto from_disk = restarted->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_TRUE(from_disk.ok()) << from_disk.status();
  EXPECT_EQ(coordinator_.fetches(), 1);
  EXPECT_TRUE(MetricHas("rtdiff_worker_checkpoint_fetches_total{result=\"cached\"} 1"));
}

struct CorruptionCase {
  std::string file;
  FakeCoordinator::Corruption corruption;
};

class CheckpointCacheCorruptionTest : public CheckpointCacheTest,
                                      public ::testing::WithParamInterface<CorruptionCase> {};

TEST_P(CheckpointCacheCorruptionTest, FlippedByteIsRefusedNamingFileAndDigestAndNotCached) {
  coordinator_.SetCorruption(GetParam().file, GetParam().corruption);
  auto cache = NewCache();
  auto synthesizer = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_FALSE(synthesizer.ok());
  EXPECT_EQ(synthesizer.status().code(), absl::StatusCode::kFailedPrecondition)
      << synthesizer.status();
  const std::string message(synthesizer.status().message());
  EXPECT_NE(message.find(GetParam().file), std::string::npos) << message;
  EXPECT_NE(message.find(digest_), std::string::npos) << message;
  EXPECT_NE(message.find("tiny@1"), std::string::npos) << message;
  EXPECT_TRUE(CacheEntries().empty());  // nothing cached, no temp directory left
  EXPECT_TRUE(MetricHas("rtdiff_worker_checkpoint_fetches_total{result=\"corrupt\"} 1"));
}

INSTANTIATE_TEST_SUITE_P(
    Files, CheckpointCacheCorruptionTest,
    ::testing::Values(
        // Caught by the announced per-file sha256.
        CorruptionCase{kWeightsFile, FakeCoordinator::Corruption::kFlipByteAnnounceOriginal},
        CorruptionCase{kStatePoolFile, FakeCoordinator::Corruption::kFlipByteAnnounceOriginal},
        // Announced consistently with the bad bytes: caught by the manifest's sha256.
        CorruptionCase{kWeightsFile, FakeCoordinator::Corruption::kFlipByteAnnounceFlipped},
        CorruptionCase{kLossLogFile, FakeCoordinator::Corruption::kFlipByteAnnounceFlipped},
        // The manifest itself: caught by the digest.
        CorruptionCase{kManifestFile, FakeCoordinator::Corruption::kFlipByteAnnounceOriginal}));

TEST_F(CheckpointCacheTest, CorruptCachedCopyIsDeletedAndFetchedAgain) {
  ASSERT_TRUE(NewCache()->EnsureOnDisk("tiny@1", digest_).ok());
  ASSERT_EQ(coordinator_.fetches(), 1);
  const fs::path cached_weights = fs::path(NewCache()->PathFor(digest_)) / kWeightsFile;
  const std::string good = ReadBytes(cached_weights);
  FlipByte(cached_weights);

  auto cache = NewCache();
  auto synthesizer = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  ASSERT_TRUE(synthesizer.ok()) << synthesizer.status();
  EXPECT_EQ(coordinator_.fetches(), 2);
  EXPECT_EQ(ReadBytes(cached_weights), good);
  EXPECT_EQ(CacheEntries(), std::vector<std::string>{digest_});
}

TEST_F(CheckpointCacheTest, CachedCopyWithAnotherManifestIsFetchedAgain) {
  auto cache = NewCache();
  ASSERT_TRUE(cache->EnsureOnDisk("tiny@1", digest_).ok());
  // A valid checkpoint, but not this digest's (e.g. a directory copied by hand).
  const fs::path cached = cache->PathFor(digest_);
  fs::remove_all(cached);
  testing::TinyCheckpointOptions other;
  other.sampling_steps = 7;
  ASSERT_TRUE(testing::MakeTinyCheckpoint(cached.string(), other).ok());
  ASSERT_TRUE(NewCache()->EnsureOnDisk("tiny@1", digest_).ok());
  EXPECT_EQ(coordinator_.fetches(), 2);
  EXPECT_EQ(ReadBytes(cached / kManifestFile), ReadBytes(fs::path(source_dir_) / kManifestFile));
}

TEST_F(CheckpointCacheTest, ConcurrentRequestsForOneDigestShareOneFetch) {
  auto cache = NewCache();
  std::vector<std::thread> threads;
  std::vector<const Synthesizer*> got(4, nullptr);
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      auto s = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
      if (s.ok()) got[i] = s->get();
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(coordinator_.fetches(), 1);
  for (const Synthesizer* s : got) EXPECT_EQ(s, got[0]);
  EXPECT_NE(got[0], nullptr);
}

TEST_F(CheckpointCacheTest, UnknownDigestIsTheCoordinatorsNotFound) {
  auto cache = NewCache();
  const std::string unknown(64, 'a');
  auto synthesizer = cache->GetSynthesizer("tiny@1", unknown, NoOodOptions());
  EXPECT_EQ(synthesizer.status().code(), absl::StatusCode::kNotFound) << synthesizer.status();
  EXPECT_TRUE(CacheEntries().empty());
}

TEST_F(CheckpointCacheTest, MalformedDigestIsInvalidArgumentWithoutAFetch) {
  auto cache = NewCache();
  for (const std::string& digest :
       std::vector<std::string>{"", "../../etc", std::string(64, 'G'), digest_.substr(1)}) {
    auto synthesizer = cache->GetSynthesizer("tiny@1", digest, NoOodOptions());
    EXPECT_EQ(synthesizer.status().code(), absl::StatusCode::kInvalidArgument) << digest;
  }
  EXPECT_EQ(coordinator_.fetches(), 0);
}

TEST_F(CheckpointCacheTest, OodTruncationWithoutADetectorIsFailedPrecondition) {
  auto cache = NewCache();
  SynthesisOptions options = NoOodOptions();
  options.ood_truncation = true;  // the tiny checkpoint has no OOD detector
  auto synthesizer = cache->GetSynthesizer("tiny@1", digest_, options);
  EXPECT_EQ(synthesizer.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(synthesizer.status().message().find("ood_truncation"), absl::string_view::npos)
      << synthesizer.status();
}

TEST_F(CheckpointCacheTest, StaleFetchDirectoriesOfDeadProcessesAreRemovedAtStart) {
  fs::create_directories(root_ / "cache");
  // pid 2^22 + 1 is above Linux's pid_max limit, so no such process exists.
  const fs::path stale = root_ / "cache" / (".fetch-" + digest_ + "-4194305-0000abcd");
  const fs::path ours =
      root_ / "cache" / (".fetch-" + digest_ + "-" + std::to_string(::getppid()) + "-0000abcd");
  fs::create_directories(stale);
  fs::create_directories(ours);
  auto cache = NewCache();
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(ours));  // a live process's fetch is left alone
}

TEST_F(CheckpointCacheTest, FetchFailsWithTheTransportStatusWhenTheCoordinatorIsGone) {
  server_->Shutdown();
  auto cache = NewCache();
  auto synthesizer = cache->GetSynthesizer("tiny@1", digest_, NoOodOptions());
  EXPECT_EQ(synthesizer.status().code(), absl::StatusCode::kUnavailable) << synthesizer.status();
  EXPECT_TRUE(CacheEntries().empty());
  EXPECT_TRUE(MetricHas("rtdiff_worker_checkpoint_fetches_total{result=\"failed\"} 1"));
}

}  // namespace
}  // namespace rtdiff
