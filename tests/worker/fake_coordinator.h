// A test double for the worker: an in-process fake of the coordinator's WorkerGateway served on
// 127.0.0.1 by a real gRPC server (the checkpoints it serves: tests/support/checkpoint_fixture.h).
//
// FakeCoordinator::FetchCheckpoint streams the files of the checkpoints it was given, in 1000-byte
// chunks, optionally corrupting one file. Connect runs a scripted session: it records every
// message the worker sends, answers RegisterWorker with Registered, and writes whatever the test
// queued with Send().
//
// Thread-safety: every FakeCoordinator method may be called from any thread.
#ifndef RTDIFF_TESTS_WORKER_FAKE_COORDINATOR_H_
#define RTDIFF_TESTS_WORKER_FAKE_COORDINATOR_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "rtdiff/v1/worker.grpc.pb.h"

namespace rtdiff::testing {

class FakeCoordinator final : public v1::WorkerGateway::Service {
 public:
  enum class Corruption {
    kNone,
    kFlipByteAnnounceOriginal,  // one byte flipped, the original file's sha256 announced
    kFlipByteAnnounceFlipped,   // one byte flipped, the flipped file's sha256 announced
  };

  void AddCheckpoint(const std::string& digest, const std::string& dir);
  void SetCorruption(const std::string& file_name, Corruption corruption);
  int fetches() const;

  // Queues a message for the current (or next) Connect session.
  void Send(const v1::CoordinatorMessage& message);
  // Every message the worker sent, over all sessions, in order.
  std::vector<v1::WorkerMessage> Received() const;
  // Waits until `predicate` holds for Received(); false after `timeout`.
  bool WaitFor(const std::function<bool(const std::vector<v1::WorkerMessage>&)>& predicate,
               absl::Duration timeout);
  // Connect sessions started so far.
  int sessions() const;
  // Ends every open Connect session with UNAVAILABLE.
  void DropSessions();
  int64_t heartbeat_interval_ms = 50;

  grpc::Status FetchCheckpoint(grpc::ServerContext* context,
                               const v1::FetchCheckpointRequest* request,
                               grpc::ServerWriter<v1::CheckpointChunk>* writer) override;
  grpc::Status Connect(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::CoordinatorMessage, v1::WorkerMessage>* stream) override;

 private:
  mutable absl::Mutex mu_;
  absl::flat_hash_map<std::string, std::string> checkpoints_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, Corruption> corruptions_ ABSL_GUARDED_BY(mu_);
  int fetches_ ABSL_GUARDED_BY(mu_) = 0;
  std::deque<v1::CoordinatorMessage> outgoing_ ABSL_GUARDED_BY(mu_);
  std::vector<v1::WorkerMessage> received_ ABSL_GUARDED_BY(mu_);
  int sessions_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t drop_epoch_ ABSL_GUARDED_BY(mu_) = 0;
};

// A gRPC server on 127.0.0.1 serving `service` (not owned). `port` 0 picks a free port.
class FakeServer {
 public:
  FakeServer(grpc::Service* service, int port = 0);
  ~FakeServer();
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  void Shutdown();

 private:
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
};

}  // namespace rtdiff::testing

#endif  // RTDIFF_TESTS_WORKER_FAKE_COORDINATOR_H_
