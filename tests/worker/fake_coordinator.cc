#include "tests/worker/fake_coordinator.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "common/base/sha256.h"
#include "common/checkpoint/checkpoint.h"

namespace rtdiff::testing {
namespace {

namespace fs = std::filesystem;

constexpr size_t kChunkBytes = 1000;

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

}  // namespace

void FakeCoordinator::AddCheckpoint(const std::string& digest, const std::string& dir) {
  absl::MutexLock lock(&mu_);
  checkpoints_[digest] = dir;
}

void FakeCoordinator::SetCorruption(const std::string& file_name, Corruption corruption) {
  absl::MutexLock lock(&mu_);
  corruptions_[file_name] = corruption;
}

int FakeCoordinator::fetches() const {
  absl::MutexLock lock(&mu_);
  return fetches_;
}

grpc::Status FakeCoordinator::FetchCheckpoint(grpc::ServerContext* context,
                                              const v1::FetchCheckpointRequest* request,
                                              grpc::ServerWriter<v1::CheckpointChunk>* writer) {
  std::string dir;
  absl::flat_hash_map<std::string, Corruption> corruptions;
  {
    absl::MutexLock lock(&mu_);
    ++fetches_;
    auto it = checkpoints_.find(request->digest());
    if (it == checkpoints_.end()) {
      return grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown digest " + request->digest());
    }
    dir = it->second;
    corruptions = corruptions_;
  }
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  for (const std::string& name : names) {
    std::string bytes = ReadBytes(fs::path(dir) / name);
    std::string sha = name == kManifestFile ? "" : Sha256Hex(bytes.data(), bytes.size());
    auto corruption = corruptions.find(name);
    if (corruption != corruptions.end() && corruption->second != Corruption::kNone) {
      bytes[bytes.size() / 2] ^= 0x01;
      if (corruption->second == Corruption::kFlipByteAnnounceFlipped && !sha.empty()) {
        sha = Sha256Hex(bytes.data(), bytes.size());
      }
    }
    for (size_t offset = 0; offset == 0 || offset < bytes.size(); offset += kChunkBytes) {
      v1::CheckpointChunk chunk;
      chunk.set_file_name(name);
      chunk.set_file_size(static_cast<int64_t>(bytes.size()));
      chunk.set_file_sha256(sha);
      chunk.set_offset(static_cast<int64_t>(offset));
      chunk.set_data(bytes.substr(offset, kChunkBytes));
      if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "gone");
      if (bytes.empty()) break;
    }
  }
  return grpc::Status::OK;
}

void FakeCoordinator::Send(const v1::CoordinatorMessage& message) {
  absl::MutexLock lock(&mu_);
  outgoing_.push_back(message);
}

std::vector<v1::WorkerMessage> FakeCoordinator::Received() const {
  absl::MutexLock lock(&mu_);
  return received_;
}

bool FakeCoordinator::WaitFor(
    const std::function<bool(const std::vector<v1::WorkerMessage>&)>& predicate,
    absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  auto holds = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return predicate(received_); };
  return mu_.AwaitWithTimeout(absl::Condition(&holds), timeout);
}

int FakeCoordinator::sessions() const {
  absl::MutexLock lock(&mu_);
  return sessions_;
}

void FakeCoordinator::DropSessions() {
  absl::MutexLock lock(&mu_);
  ++drop_epoch_;
}

grpc::Status FakeCoordinator::Connect(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) {
  v1::WorkerMessage first;
  if (!stream->Read(&first) || !first.has_register_()) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "first message must be register");
  }
  int64_t epoch;
  {
    absl::MutexLock lock(&mu_);
    received_.push_back(first);
    ++sessions_;
    epoch = drop_epoch_;
  }
  v1::CoordinatorMessage registered;
  registered.mutable_registered()->set_coordinator_version("fake");
  registered.mutable_registered()->set_heartbeat_interval_ms(heartbeat_interval_ms);
  if (!stream->Write(registered)) return grpc::Status(grpc::StatusCode::CANCELLED, "gone");

  std::thread reader([&] {
    v1::WorkerMessage message;
    while (stream->Read(&message)) {
      absl::MutexLock lock(&mu_);
      received_.push_back(message);
    }
  });
  grpc::Status status = grpc::Status::OK;
  while (true) {
    std::deque<v1::CoordinatorMessage> batch;
    {
      absl::MutexLock lock(&mu_);
      auto wake = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return !outgoing_.empty() || drop_epoch_ != epoch;
      };
      mu_.AwaitWithTimeout(absl::Condition(&wake), absl::Milliseconds(20));
      if (drop_epoch_ != epoch) {
        status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "dropped by the test");
        break;
      }
      batch.swap(outgoing_);
    }
    if (context->IsCancelled()) {
      status = grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
      break;
    }
    for (const v1::CoordinatorMessage& m : batch) stream->Write(m);
  }
  context->TryCancel();  // ends the reader's Read
  reader.join();
  return status;
}

FakeServer::FakeServer(grpc::Service* service, int port) {
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                           &port_);
  builder.RegisterService(service);
  server_ = builder.BuildAndStart();
}

FakeServer::~FakeServer() { Shutdown(); }

void FakeServer::Shutdown() {
  if (server_ == nullptr) return;
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
  server_->Wait();
  server_.reset();
}

}  // namespace rtdiff::testing
