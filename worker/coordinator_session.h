// CoordinatorSession: the worker's side of WorkerGateway.Connect (proto/rtdiff/v1/worker.proto),
// kept up for the life of the process.
//
// One session: open the stream, send RegisterWorker{worker_id, slots, threads, version,
// protocol_version = 1}, wait for Registered (at most register_timeout_ms), then heartbeat every
// Registered.heartbeat_interval_ms with the busy slot count and every held job's progress
// (JobRunner::JobsProgress, for the coordinator's job leases), hand JobAssignments to the
// JobRunner, pass CancelJob on to it, and stream each job's outcome back (JobResultChunks with
// `last` on the final one, or one JobFailure; see common/rpc/job_messages.h). A job cancelled by
// CancelJob is answered with JobFailure{CANCELLED, retryable = false}, unless it had already
// completed, in which case its result was sent. Writes go out one at a time from one writer
// thread; reads run on the thread calling Run(); sampling runs on the JobRunner's pool.
//
// When the stream breaks (coordinator gone, protocol error, no Registered in time) every job of
// that session is cancelled — the coordinator discards a lost session's partial work and re-runs
// it — and any of their outcomes still arriving are dropped. The worker then reconnects, forever,
// with exponential backoff: initial_backoff_ms doubling up to max_backoff_ms, each wait jittered
// by ±20%, reset to the initial value after every session that registered.
//
// Thread-safety: Run() is called once, from one thread; Stop() from any thread (not from a
// signal handler). The session must not be destroyed while Run() is executing.
#ifndef RTDIFF_WORKER_COORDINATOR_SESSION_H_
#define RTDIFF_WORKER_COORDINATOR_SESSION_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <random>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/rpc/transport.h"
#include "rtdiff/v1/worker.pb.h"
#include "worker/job_runner.h"

namespace grpc {
class Channel;
class ClientContext;
}  // namespace grpc

namespace rtdiff {

inline constexpr int kWorkerProtocolVersion = 1;

// A channel to the coordinator at `address` ("HOST:PORT") whose own reconnect backoff matches the
// session's (100 ms initial, 5 s at most), that accepts messages up to 64 MiB and that pings every
// 10 s (5 s timeout) so a silently vanished coordinator ends the session. TLS (this worker's
// certificate shown, the coordinator's verified against the CA) when `transport` has files.
std::shared_ptr<grpc::Channel> MakeCoordinatorChannel(const std::string& address,
                                                      const TransportOptions& transport = {});

class CoordinatorSession {
 public:
  struct Options {
    std::string coordinator;              // "HOST:PORT", for logs; required
    std::string worker_id;                // required
    int threads = 1;                      // compute threads per job, reported at registration; >= 1
    std::string version;                  // rtdiff version, reported at registration
    int64_t initial_backoff_ms = 100;     // first wait before reconnecting; > 0
    int64_t max_backoff_ms = 5000;        // longest wait; >= initial_backoff_ms
    int64_t register_timeout_ms = 10000;  // a session without Registered by then is dropped; > 0
    // Used when Registered.heartbeat_interval_ms is not positive; > 0.
    int64_t default_heartbeat_interval_ms = 1000;
    // Called on the Run() thread with true once a session is registered and with false when a
    // registered session ends. Optional.
    std::function<void(bool registered)> on_registration_change;
  };

  // Takes the runner; its slots are reported at registration. INVALID_ARGUMENT naming the field
  // when an option is out of range.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<CoordinatorSession>> Create(
      const Options& options, std::shared_ptr<grpc::Channel> channel,
      std::unique_ptr<JobRunner> runner);
  // Stops the runner (cancelling its jobs) and joins it.
  ~CoordinatorSession();
  CoordinatorSession(const CoordinatorSession&) = delete;
  CoordinatorSession& operator=(const CoordinatorSession&) = delete;

  // Connects, serves and reconnects until Stop(); then cancels the current session's jobs and
  // returns.
  void Run();
  // Makes Run() return soon. Idempotent.
  void Stop();
  // A graceful end (SIGTERM): tells the coordinator this worker is draining, refuses new jobs
  // (JobFailure UNAVAILABLE, retryable), hands back the jobs that have not started (CANCELLED),
  // lets the running ones finish for up to `grace` and hands back what is still running then,
  // flushes every result, half-closes the stream and makes Run() return without reconnecting.
  // Blocks until then (at most grace + ~20 s). Call from any thread but the Run() thread.
  void Drain(absl::Duration grace);

  JobRunner& runner() { return *runner_; }
  // Sessions that reached Registered so far.
  int64_t registrations() const;

 private:
  class Stream;
  struct SessionEnd {
    bool registered = false;
    absl::Status status;
  };

  CoordinatorSession(const Options& options, std::shared_ptr<grpc::Channel> channel,
                     std::unique_ptr<JobRunner> runner);
  SessionEnd RunSession();
  // Handles one message of session `generation`; false on a protocol violation.
  bool Handle(const v1::CoordinatorMessage& message, uint64_t generation);
  void HandleAssignment(const v1::JobAssignment& assignment, uint64_t generation);
  void OnJobDone(uint64_t generation, const std::string& job_id, JobOutcome outcome);
  void Enqueue(uint64_t generation, std::vector<v1::WorkerMessage> messages);
  void WriterLoop(Stream* stream, grpc::ClientContext* context, uint64_t generation);
  bool SessionOpen(uint64_t generation) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  int64_t JitteredMs(int64_t ms);

  const Options options_;
  const std::shared_ptr<grpc::Channel> channel_;
  const std::unique_ptr<JobRunner> runner_;

  mutable absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool draining_ ABSL_GUARDED_BY(mu_) = false;   // Drain(): no new jobs, no reconnect
  bool finishing_ ABSL_GUARDED_BY(mu_) = false;  // Drain(): half-close once the outbox is empty
  bool writes_done_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t generation_ ABSL_GUARDED_BY(mu_) = 0;  // the current session's
  bool session_open_ ABSL_GUARDED_BY(mu_) = false;
  bool registered_ ABSL_GUARDED_BY(mu_) = false;
  int64_t heartbeat_interval_ms_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t registrations_ ABSL_GUARDED_BY(mu_) = 0;
  std::deque<v1::WorkerMessage> outbox_ ABSL_GUARDED_BY(mu_);
  grpc::ClientContext* context_ ABSL_GUARDED_BY(mu_) = nullptr;
  std::mt19937_64 jitter_rng_;  // Run() thread only
};

}  // namespace rtdiff

#endif  // RTDIFF_WORKER_COORDINATOR_SESSION_H_
