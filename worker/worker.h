// Worker: one rtdiff worker — its metrics, health port, checkpoint cache, job slots and the
// session with its coordinator — as an object, so that `rtdiff-worker` is flag parsing around
// it and a test can run one in its own process beside a Coordinator. It mirrors
// server/coordinator.h: Start, then Drain (SIGTERM) or Stop (SIGINT), then Wait.
//
//   auto worker = Worker::Start(options);   // serving metrics/health, connecting in background
//   ...
//   (*worker)->Drain(absl::Seconds(30));     // or Stop()
//   (*worker)->Wait();
//
// Thread-safety: Drain, Stop and Wait may be called from any thread; Drain and Wait block.
#ifndef RTDIFF_WORKER_WORKER_H_
#define RTDIFF_WORKER_WORKER_H_

#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "common/rpc/transport.h"

namespace rtdiff {

class CheckpointCache;
class CoordinatorSession;
class HealthServer;
class WorkerMetrics;

struct WorkerOptions {
  std::string coordinator;     // HOST:PORT (required)
  TransportOptions transport;  // TLS for the channel (common/rpc/transport.h)
  std::string worker_id;       // required; with TLS the certificate's SPIFFE ID is what counts
  int threads = 0;             // compute threads per job (0 = the cores); results depend on it
  int slots = 1;               // jobs at once
  std::string cache_dir;       // checkpoint cache (required)
  // Used instead when cache_dir cannot be used and was not asked for explicitly (a read-only
  // home in a container); empty: no fallback.
  std::string fallback_cache_dir;
  std::string metrics_listen;  // HOST:PORT of GET /metrics; empty: not served
  std::string health_listen;   // HOST:PORT of grpc.health.v1 (SERVING while registered)
  std::string version;         // reported at registration
  // Called once by Start when the ports are bound, before the session first connects (so what
  // it prints comes before the first registration). Optional.
  std::function<void(int metrics_port, int health_port)> on_listening;
  // Called (on the session's thread) with true when registered, false when that session ends.
  std::function<void(bool registered)> on_registration_change;
};

class Worker {
 public:
  // Configures the compute threads (process-wide), starts metrics and health, opens the cache
  // and starts the session on a thread of its own. INVALID_ARGUMENT / FAILED_PRECONDITION
  // prefixed with the flag's name ("--metrics-listen: …", "--cache-dir: …", "--threads: …")
  // when a part cannot start.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<Worker>> Start(const WorkerOptions& options);
  ~Worker();  // Stop() and Wait() unless done
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  // The bound ports (0 when not served) and the compute threads each job uses.
  int metrics_port() const;
  int health_port() const;
  int threads() const { return threads_; }

  // Refuses new jobs, lets running ones finish for up to `grace`, hands back the rest, flushes
  // results and ends the session (CoordinatorSession::Drain); cancels checkpoint fetches.
  // Blocks until then.
  void Drain(absl::Duration grace);
  // Ends the session now: its jobs are cancelled (the coordinator re-runs them). Idempotent.
  void Stop();
  // Blocks until the session has ended (after Drain or Stop) and its jobs are joined.
  void Wait();

 private:
  Worker() = default;

  int threads_ = 0;
  std::unique_ptr<WorkerMetrics> metrics_;
  std::unique_ptr<HealthServer> health_;
  std::unique_ptr<CheckpointCache> cache_;
  std::unique_ptr<CoordinatorSession> session_;
  std::thread run_;
  std::once_flag joined_;
};

}  // namespace rtdiff

#endif  // RTDIFF_WORKER_WORKER_H_
