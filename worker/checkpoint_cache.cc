#include "worker/checkpoint_cache.h"

#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <random>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "common/base/sha256.h"
#include "common/base/status_macros.h"
#include "common/checkpoint/checkpoint.h"
#include "common/ood/ood_detector.h"
#include "common/rpc/wire_format.h"
#include "rtdiff/v1/worker.grpc.pb.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

constexpr char kFetchPrefix[] = ".fetch-";
constexpr char kTrashPrefix[] = ".trash-";
constexpr size_t kMaxSynthesizersPerCheckpoint = 32;

bool IsDigest(const std::string& digest) {
  if (digest.size() != 64) return false;
  for (char c : digest) {
    if (!absl::ascii_isdigit(c) && !(c >= 'a' && c <= 'f')) return false;
  }
  return true;
}

// A plain file name: no directory part, not "." or "..", no NUL.
bool IsPlainFileName(const std::string& name) {
  return !name.empty() && name != "." && name != ".." &&
         name.find_first_of(std::string("/\\\0", 3)) == std::string::npos;
}

// A unique sibling name: <prefix><digest>-<pid>-<random>.
std::string UniqueName(const char* prefix, const std::string& digest) {
  static std::atomic<uint64_t> counter{0};
  std::random_device device;
  return absl::StrCat(prefix, digest, "-", ::getpid(), "-",
                      absl::Hex(device() ^ (counter.fetch_add(1) << 32), absl::kZeroPad8));
}

bool ProcessAlive(int64_t pid) {
  return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM);
}

absl::Status WithPrefix(const absl::Status& status, const std::string& prefix) {
  return absl::Status(status.code(), absl::StrCat(prefix, status.message()));
}

// sha256(manifest.json) of the copy at `dir` must equal `digest`.
absl::Status CheckManifestDigest(const std::string& dir, const std::string& model,
                                 const std::string& digest) {
  absl::StatusOr<std::string> actual = Sha256OfFile((fs::path(dir) / kManifestFile).string());
  if (!actual.ok()) return actual.status();
  if (*actual != digest) {
    return absl::FailedPreconditionError(absl::StrCat("checkpoint ", model, ": ", kManifestFile,
                                                      " has sha256 ", *actual,
                                                      ", expected the digest ", digest));
  }
  return absl::OkStatus();
}

// Receives one file of a FetchCheckpoint stream into a directory.
class FileReceiver {
 public:
  FileReceiver(std::string dir, std::string context)
      : dir_(std::move(dir)), context_(std::move(context)) {}

  absl::Status Accept(const v1::CheckpointChunk& chunk) {
    if (!open_ || chunk.file_name() != name_) {
      if (open_) RTDIFF_RETURN_IF_ERROR(Close());
      RTDIFF_RETURN_IF_ERROR(Open(chunk));
    }
    if (chunk.offset() != written_) {
      return Fail(absl::StrCat("file ", name_, ": chunk at offset ", chunk.offset(),
                               ", expected offset ", written_));
    }
    if (written_ + static_cast<int64_t>(chunk.data().size()) > size_) {
      return Fail(absl::StrCat("file ", name_, ": more than the announced ", size_, " bytes"));
    }
    out_.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
    if (!out_) return absl::InternalError(absl::StrCat("cannot write ", path_));
    written_ += static_cast<int64_t>(chunk.data().size());
    return absl::OkStatus();
  }

  // Ends the last file; then `received` lists every file name.
  absl::Status Finish() { return open_ ? Close() : absl::OkStatus(); }
  const std::vector<std::string>& received() const { return received_; }

 private:
  absl::Status Fail(const std::string& what) const {
    return absl::FailedPreconditionError(absl::StrCat(context_, what));
  }

  absl::Status Open(const v1::CheckpointChunk& chunk) {
    name_ = chunk.file_name();
    if (!IsPlainFileName(name_)) return Fail(absl::StrCat("bad file name '", name_, "'"));
    for (const std::string& seen : received_) {
      if (seen == name_) return Fail(absl::StrCat("file ", name_, " was sent twice"));
    }
    if (chunk.file_size() < 0) {
      return Fail(absl::StrCat("file ", name_, ": negative size ", chunk.file_size()));
    }
    size_ = chunk.file_size();
    announced_sha256_ = chunk.file_sha256();
    written_ = 0;
    path_ = (fs::path(dir_) / name_).string();
    out_.open(path_, std::ios::binary | std::ios::trunc);
    if (!out_) return absl::InternalError(absl::StrCat("cannot create ", path_));
    open_ = true;
    received_.push_back(name_);
    return absl::OkStatus();
  }

  absl::Status Close() {
    open_ = false;
    out_.close();
    if (!out_) return absl::InternalError(absl::StrCat("cannot write ", path_));
    if (written_ != size_) {
      return Fail(absl::StrCat("file ", name_, " has ", written_,
                               " bytes but the coordinator announced ", size_));
    }
    if (announced_sha256_.empty()) return absl::OkStatus();  // manifest.json: the digest covers it
    absl::StatusOr<std::string> actual = Sha256OfFile(path_);
    if (!actual.ok()) return actual.status();
    if (*actual != announced_sha256_) {
      return Fail(absl::StrCat("file ", name_, " has sha256 ", *actual,
                               " but the coordinator announced ", announced_sha256_));
    }
    return absl::OkStatus();
  }

  const std::string dir_;
  const std::string context_;  // "checkpoint <model> (digest <d>): "
  std::vector<std::string> received_;
  std::ofstream out_;
  bool open_ = false;
  std::string name_, path_, announced_sha256_;
  int64_t size_ = 0, written_ = 0;
};

}  // namespace

struct CheckpointCache::Loaded {
  std::string model;  // name@version it was first loaded for
  std::string digest;
  std::shared_ptr<const DiffusionModel> diffusion_model;
  std::shared_ptr<const OodDetector> detector;  // null when the checkpoint has none
  std::shared_ptr<const StatePool> pool;
  absl::Mutex mu;
  absl::flat_hash_map<std::string, std::shared_ptr<const Synthesizer>> synthesizers
      ABSL_GUARDED_BY(mu);
};

struct CheckpointCache::LoadAttempt {
  bool done = false;  // guarded by CheckpointCache::mu_
  absl::StatusOr<std::shared_ptr<Loaded>> result = absl::UnknownError("loading");
};

absl::StatusOr<std::unique_ptr<CheckpointCache>> CheckpointCache::Create(
    const Options& options, std::shared_ptr<grpc::Channel> channel) {
  if (options.cache_dir.empty()) return absl::InvalidArgumentError("cache_dir is required");
  if (options.max_loaded_checkpoints < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_loaded_checkpoints must be >= 1, got ", options.max_loaded_checkpoints));
  }
  if (options.fetch_timeout_ms <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("fetch_timeout_ms must be > 0, got ", options.fetch_timeout_ms));
  }
  if (channel == nullptr) return absl::InvalidArgumentError("no channel to the coordinator");
  std::error_code ec;
  fs::create_directories(options.cache_dir, ec);
  if (!fs::is_directory(options.cache_dir)) {
    return absl::FailedPreconditionError(
        absl::StrCat("cache directory ", options.cache_dir, " cannot be created",
                     ec ? absl::StrCat(": ", ec.message()) : std::string(" (not a directory)")));
  }
  std::unique_ptr<CheckpointCache> cache(new CheckpointCache(options, std::move(channel)));
  cache->RemoveStaleTempDirs();
  return cache;
}

CheckpointCache::CheckpointCache(const Options& options, std::shared_ptr<grpc::Channel> channel)
    : options_(options), channel_(std::move(channel)) {}

CheckpointCache::~CheckpointCache() = default;

std::string CheckpointCache::PathFor(const std::string& digest) const {
  return (fs::path(options_.cache_dir) / digest).string();
}

absl::StatusOr<std::shared_ptr<const Synthesizer>> CheckpointCache::GetSynthesizer(
    const std::string& model, const std::string& digest, const SynthesisOptions& options) {
  if (absl::Status valid = ValidateSynthesisOptions(options); !valid.ok()) {
    return WithPrefix(valid, "options: ");
  }
  absl::StatusOr<std::shared_ptr<Loaded>> loaded = GetLoaded(model, digest);
  if (!loaded.ok()) return loaded.status();
  Loaded& l = **loaded;
  const std::string key = SynthesisOptionsKey(options);
  absl::MutexLock lock(&l.mu);
  if (auto it = l.synthesizers.find(key); it != l.synthesizers.end()) return it->second;
  if (options.ood_truncation && l.detector == nullptr) {
    return OodDetectorMissingError(absl::StrCat("model ", model, " (digest ", digest, ")"));
  }
  absl::StatusOr<std::unique_ptr<Synthesizer>> synthesizer =
      Synthesizer::Create(l.diffusion_model, l.detector, l.pool, options);
  if (!synthesizer.ok()) {
    return WithPrefix(synthesizer.status(), absl::StrCat("model ", model, ": "));
  }
  if (l.synthesizers.size() >= kMaxSynthesizersPerCheckpoint) l.synthesizers.clear();
  std::shared_ptr<const Synthesizer> shared = std::move(synthesizer).value();
  l.synthesizers.emplace(key, shared);
  return shared;
}

absl::StatusOr<std::shared_ptr<CheckpointCache::Loaded>> CheckpointCache::GetLoaded(
    const std::string& model, const std::string& digest) {
  if (!IsDigest(digest)) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint_digest must be 64 lowercase hex characters, got '", digest, "'"));
  }
  std::shared_ptr<LoadAttempt> attempt;
  {
    absl::MutexLock lock(&mu_);
    for (auto it = lru_.begin(); it != lru_.end(); ++it) {
      if ((*it)->digest == digest) {
        lru_.splice(lru_.begin(), lru_, it);
        return lru_.front();
      }
    }
    if (auto it = loading_.find(digest); it != loading_.end()) {
      attempt = it->second;
      mu_.Await(absl::Condition(&attempt->done));
      return attempt->result;
    }
    attempt = std::make_shared<LoadAttempt>();
    loading_.emplace(digest, attempt);
  }
  absl::StatusOr<std::shared_ptr<Loaded>> result = Load(model, digest);
  absl::MutexLock lock(&mu_);
  if (result.ok()) {
    lru_.push_front(*result);
    while (lru_.size() > static_cast<size_t>(options_.max_loaded_checkpoints)) {
      spdlog::info("checkpoint {} (digest {}) unloaded (least recently used)", lru_.back()->model,
                   lru_.back()->digest);
      lru_.pop_back();
    }
  }
  attempt->result = result;
  attempt->done = true;
  loading_.erase(digest);
  return result;
}

absl::StatusOr<std::shared_ptr<CheckpointCache::Loaded>> CheckpointCache::Load(
    const std::string& model, const std::string& digest) {
  // LoadCheckpoint verifies every listed file as it loads.
  std::optional<Checkpoint> checkpoint;
  auto load = [&](const std::string& dir) -> absl::Status {
    absl::StatusOr<Checkpoint> loaded = LoadCheckpoint(dir);
    if (!loaded.ok()) return loaded.status();
    checkpoint = std::move(loaded).value();
    return absl::OkStatus();
  };
  const auto start = std::chrono::steady_clock::now();
  bool fetched = false;
  absl::StatusOr<std::string> dir = EnsureOnDiskImpl(model, digest, load, &fetched);
  if (!dir.ok()) return dir.status();

  auto loaded = std::make_shared<Loaded>();
  loaded->model = model;
  loaded->digest = digest;
  absl::StatusOr<std::shared_ptr<const OodDetector>> detector = LoadOodDetector(*checkpoint);
  if (!detector.ok()) {
    return WithPrefix(detector.status(),
                      absl::StrCat("checkpoint ", model, " (digest ", digest, "): "));
  }
  loaded->detector = *std::move(detector);
  loaded->diffusion_model = std::move(checkpoint->model);
  loaded->pool = std::make_shared<const StatePool>(std::move(checkpoint->pool));
  spdlog::info("checkpoint {} (digest {}) loaded from {} ({}) in {:.2f} s", model, digest, *dir,
               fetched ? "fetched" : "cached",
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return loaded;
}

absl::StatusOr<std::string> CheckpointCache::EnsureOnDisk(const std::string& model,
                                                          const std::string& digest) {
  if (!IsDigest(digest)) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint_digest must be 64 lowercase hex characters, got '", digest, "'"));
  }
  bool fetched = false;
  return EnsureOnDiskImpl(
      model, digest, [](const std::string& dir) { return VerifyCheckpoint(dir).status(); },
      &fetched);
}

absl::StatusOr<std::string> CheckpointCache::EnsureOnDiskImpl(
    const std::string& model, const std::string& digest,
    const std::function<absl::Status(const std::string&)>& check, bool* fetched) {
  const std::string dir = PathFor(digest);
  const std::string context = absl::StrCat("checkpoint ", model, " (digest ", digest, "): ");
  *fetched = false;
  for (int attempt = 0; attempt < 2; ++attempt) {
    std::error_code ec;
    if (fs::exists(dir, ec)) {
      absl::Status status = CheckManifestDigest(dir, model, digest);
      if (status.ok()) status = check(dir);
      if (status.ok()) {
        if (!*fetched) Record(kFetchCached);
        return dir;
      }
      if (*fetched) {  // a copy fetched and verified just now fails: the checkpoint is bad
        spdlog::error("{}{}", context, std::string(status.message()));
        return absl::FailedPreconditionError(absl::StrCat(context, status.message()));
      }
      spdlog::warn("{}cached copy at {} is unusable ({}); fetching it again", context, dir,
                   std::string(status.message()));
      RemoveCachedCopy(digest);
    }
    absl::Status status = Fetch(model, digest);
    if (!status.ok()) return status;
    *fetched = true;
  }
  return absl::InternalError(absl::StrCat(context, "fetched copy vanished from ", dir));
}

absl::Status CheckpointCache::Fetch(const std::string& model, const std::string& digest) {
  const std::string context = absl::StrCat("checkpoint ", model, " (digest ", digest, "): ");
  const fs::path temp = fs::path(options_.cache_dir) / UniqueName(kFetchPrefix, digest);
  const auto start = std::chrono::steady_clock::now();
  std::error_code ec;
  absl::Status status;
  if (!fs::create_directory(temp, ec)) {
    status = absl::InternalError(
        absl::StrCat(context, "cannot create ", temp.string(), ": ", ec.message()));
  } else {
    status = FetchInto(model, digest, temp.string());
  }
  if (status.ok()) {
    fs::rename(temp, PathFor(digest), ec);
    if (ec) {
      if (fs::exists(PathFor(digest))) {
        spdlog::info("{}another process cached it first; using its copy", context);
      } else {
        status = absl::InternalError(absl::StrCat(context, "cannot rename ", temp.string(), " to ",
                                                  PathFor(digest), ": ", ec.message()));
      }
    }
  }
  fs::remove_all(temp, ec);
  if (status.ok()) {
    Record(kFetchFetched);
    spdlog::info("{}fetched into {} in {:.2f} s", context, PathFor(digest),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  } else if (status.code() == absl::StatusCode::kFailedPrecondition) {
    Record(kFetchCorrupt);
    spdlog::error("{}", std::string(status.message()));
  } else {
    Record(kFetchFailed);
    spdlog::warn("{}", std::string(status.message()));
  }
  return status;
}

absl::Status CheckpointCache::FetchInto(const std::string& model, const std::string& digest,
                                        const std::string& temp_dir) {
  const std::string context = absl::StrCat("checkpoint ", model, " (digest ", digest, "): ");
  grpc::ClientContext grpc_context;
  grpc_context.set_deadline(std::chrono::system_clock::now() +
                            std::chrono::milliseconds(options_.fetch_timeout_ms));
  if (!RegisterFetch(&grpc_context)) {
    return absl::CancelledError(absl::StrCat(context, "fetch cancelled (shutting down)"));
  }
  std::unique_ptr<v1::WorkerGateway::Stub> stub = v1::WorkerGateway::NewStub(channel_);
  v1::FetchCheckpointRequest request;
  request.set_model(model);
  request.set_digest(digest);
  request.set_worker_id(options_.worker_id);
  std::unique_ptr<grpc::ClientReader<v1::CheckpointChunk>> reader =
      stub->FetchCheckpoint(&grpc_context, request);
  FileReceiver receiver(temp_dir, context);
  absl::Status received;
  v1::CheckpointChunk chunk;
  while (received.ok() && reader->Read(&chunk)) received = receiver.Accept(chunk);
  if (received.ok()) {
    received = receiver.Finish();
  } else {
    grpc_context.TryCancel();
  }
  const grpc::Status rpc = reader->Finish();
  UnregisterFetch(&grpc_context);
  if (!received.ok()) return received;
  if (!rpc.ok()) {
    return WithPrefix(FromGrpcStatus(rpc), absl::StrCat(context, "FetchCheckpoint failed: "));
  }
  const auto& names = receiver.received();
  if (std::find(names.begin(), names.end(), kManifestFile) == names.end()) {
    return absl::FailedPreconditionError(
        absl::StrCat(context, "the coordinator sent no ", kManifestFile));
  }
  if (absl::Status status = CheckManifestDigest(temp_dir, model, digest); !status.ok()) {
    return status;
  }
  if (absl::StatusOr<std::string> verified = VerifyCheckpoint(temp_dir); !verified.ok()) {
    // Name files as the coordinator knows them, not by our temp directory.
    const std::string message = absl::StrReplaceAll(
        verified.status().message(), {{(fs::path(temp_dir) / "").string(), ""}, {temp_dir, "."}});
    return absl::FailedPreconditionError(absl::StrCat(context, message));
  }
  return absl::OkStatus();
}

void CheckpointCache::RemoveCachedCopy(const std::string& digest) {
  // Move it aside first so no other process sees a half-deleted directory.
  const fs::path trash = fs::path(options_.cache_dir) / UniqueName(kTrashPrefix, digest);
  std::error_code ec;
  fs::rename(PathFor(digest), trash, ec);
  fs::remove_all(ec ? fs::path(PathFor(digest)) : trash, ec);
}

void CheckpointCache::RemoveStaleTempDirs() {
  std::error_code ec;
  for (const fs::directory_entry& entry : fs::directory_iterator(options_.cache_dir, ec)) {
    const std::string name = entry.path().filename().string();
    const bool fetch = name.rfind(kFetchPrefix, 0) == 0, trash = name.rfind(kTrashPrefix, 0) == 0;
    if (!fetch && !trash) continue;
    // <prefix><digest>-<pid>-<random>
    const std::vector<std::string> parts = absl::StrSplit(name, '-');
    int64_t pid = 0;
    if (parts.size() == 4 && absl::SimpleAtoi(parts[2], &pid) && ProcessAlive(pid)) continue;
    spdlog::info("removing stale {} from the checkpoint cache", entry.path().string());
    std::error_code remove_ec;
    fs::remove_all(entry.path(), remove_ec);
  }
}

void CheckpointCache::Record(const char* result) const {
  if (options_.metrics != nullptr) options_.metrics->RecordCheckpointFetch(result);
}

bool CheckpointCache::RegisterFetch(grpc::ClientContext* context) {
  absl::MutexLock lock(&fetch_mu_);
  if (fetches_cancelled_) return false;
  fetches_.insert(context);
  return true;
}

void CheckpointCache::UnregisterFetch(grpc::ClientContext* context) {
  absl::MutexLock lock(&fetch_mu_);
  fetches_.erase(context);
}

void CheckpointCache::CancelFetches() {
  absl::MutexLock lock(&fetch_mu_);
  fetches_cancelled_ = true;
  for (grpc::ClientContext* context : fetches_) context->TryCancel();
}

}  // namespace rtdiff
