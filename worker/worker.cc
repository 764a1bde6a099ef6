#include "worker/worker.h"

#include <spdlog/spdlog.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "common/runtime/compute_threads.h"
#include "worker/checkpoint_cache.h"
#include "worker/coordinator_session.h"
#include "worker/health_server.h"
#include "worker/job_runner.h"
#include "worker/worker_metrics.h"

namespace rtdiff {
namespace {

absl::Status Prefixed(const char* flag, const absl::Status& status) {
  return absl::Status(status.code(), absl::StrCat(flag, ": ", status.message()));
}

}  // namespace

absl::StatusOr<std::unique_ptr<Worker>> Worker::Start(const WorkerOptions& options) {
  if (options.coordinator.empty()) return absl::InvalidArgumentError("--coordinator: required");
  if (options.worker_id.empty()) return absl::InvalidArgumentError("--worker-id: required");
  if (options.cache_dir.empty())
    return absl::InvalidArgumentError("--cache-dir: must not be empty");
  std::unique_ptr<Worker> worker(new Worker());
  if (absl::Status configured = ConfigureComputeThreads(options.threads); !configured.ok()) {
    return Prefixed("--threads", configured);
  }
  worker->threads_ = ConfiguredComputeThreads();
  spdlog::info("worker {}: {} slots, {} compute threads each; {}", options.worker_id, options.slots,
               worker->threads_, BlasDescription());

  absl::StatusOr<std::unique_ptr<WorkerMetrics>> metrics =
      WorkerMetrics::Create(options.metrics_listen);
  if (!metrics.ok()) return Prefixed("--metrics-listen", metrics.status());
  worker->metrics_ = std::move(metrics).value();
  if (!options.health_listen.empty()) {
    absl::StatusOr<std::unique_ptr<HealthServer>> health =
        HealthServer::Start(options.health_listen);
    if (!health.ok()) return Prefixed("--health-listen", health.status());
    worker->health_ = std::move(health).value();
  }

  std::shared_ptr<grpc::Channel> channel =
      MakeCoordinatorChannel(options.coordinator, options.transport);
  CheckpointCache::Options cache_options;
  cache_options.cache_dir = options.cache_dir;
  cache_options.metrics = worker->metrics_.get();
  cache_options.worker_id = options.worker_id;
  absl::StatusOr<std::unique_ptr<CheckpointCache>> cache =
      CheckpointCache::Create(cache_options, channel);
  if (!cache.ok() && !options.fallback_cache_dir.empty() &&
      options.cache_dir != options.fallback_cache_dir) {
    spdlog::warn("{}; using {}", std::string(cache.status().message()), options.fallback_cache_dir);
    cache_options.cache_dir = options.fallback_cache_dir;
    cache = CheckpointCache::Create(cache_options, channel);
  }
  if (!cache.ok()) return Prefixed("--cache-dir", cache.status());
  worker->cache_ = std::move(cache).value();

  JobRunner::Options runner_options;
  runner_options.slots = options.slots;
  runner_options.metrics = worker->metrics_.get();
  CheckpointCache* checkpoints = worker->cache_.get();
  absl::StatusOr<std::unique_ptr<JobRunner>> runner =
      JobRunner::Create(runner_options, [checkpoints](const JobSpec& spec) {
        return checkpoints->GetSynthesizer(spec.model, spec.checkpoint_digest, spec.options);
      });
  if (!runner.ok()) return Prefixed("--slots", runner.status());

  CoordinatorSession::Options session_options;
  session_options.coordinator = options.coordinator;
  session_options.worker_id = options.worker_id;
  session_options.threads = worker->threads_;
  session_options.version = options.version;
  HealthServer* health = worker->health_.get();
  session_options.on_registration_change =
      [health, notify = options.on_registration_change](bool registered) {
        if (health != nullptr) health->SetServing(registered);
        if (notify) notify(registered);
      };
  absl::StatusOr<std::unique_ptr<CoordinatorSession>> session =
      CoordinatorSession::Create(session_options, channel, std::move(runner).value());
  if (!session.ok()) return session.status();
  worker->session_ = std::move(session).value();
  if (options.on_listening) options.on_listening(worker->metrics_port(), worker->health_port());
  worker->run_ = std::thread([session = worker->session_.get()] { session->Run(); });
  return worker;
}

Worker::~Worker() {
  if (session_ == nullptr) return;  // Start failed before the session existed
  Stop();
  Wait();
}

int Worker::metrics_port() const { return metrics_->listening_port(); }

int Worker::health_port() const { return health_ == nullptr ? 0 : health_->port(); }

void Worker::Drain(absl::Duration grace) {
  session_->Drain(grace);
  cache_->CancelFetches();
}

void Worker::Stop() {
  session_->Stop();
  cache_->CancelFetches();
}

void Worker::Wait() {
  std::call_once(joined_, [this] {
    if (run_.joinable()) run_.join();
  });
}

}  // namespace rtdiff
