#include "worker/worker_metrics.h"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include "absl/strings/str_cat.h"
#include "common/runtime/metrics_http_server.h"

namespace rtdiff {

struct WorkerMetrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Counter>& jobs = prometheus::BuildCounter()
                                                      .Name("rtdiff_worker_jobs_total")
                                                      .Help("Jobs finished, by status code")
                                                      .Register(*registry);
  prometheus::Histogram& job_duration =
      prometheus::BuildHistogram()
          .Name("rtdiff_worker_job_duration_seconds")
          .Help("Sampling time of a job")
          .Register(*registry)
          .Add({}, prometheus::Histogram::BucketBoundaries{0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 25,
                                                           50, 100, 250, 500});
  prometheus::Counter& sampler_steps = prometheus::BuildCounter()
                                           .Name("rtdiff_worker_sampler_steps_total")
                                           .Help("Heun sampling steps run by finished jobs")
                                           .Register(*registry)
                                           .Add({});
  prometheus::Gauge& busy_slots = prometheus::BuildGauge()
                                      .Name("rtdiff_worker_busy_slots")
                                      .Help("Jobs running now")
                                      .Register(*registry)
                                      .Add({});
  prometheus::Family<prometheus::Counter>& fetches =
      prometheus::BuildCounter()
          .Name("rtdiff_worker_checkpoint_fetches_total")
          .Help("Checkpoints resolved for loading, by result (fetched, cached, corrupt, failed)")
          .Register(*registry);
  std::unique_ptr<MetricsHttpServer> http;  // declared last: stopped before the rest goes
};

WorkerMetrics::WorkerMetrics(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WorkerMetrics::~WorkerMetrics() = default;

absl::StatusOr<std::unique_ptr<WorkerMetrics>> WorkerMetrics::Create(
    const std::string& listen_address) {
  auto impl = std::make_unique<Impl>();
  if (!listen_address.empty()) {
    Impl* metrics = impl.get();
    absl::StatusOr<std::unique_ptr<MetricsHttpServer>> http = MetricsHttpServer::Start(
        listen_address,
        [metrics] { return prometheus::TextSerializer().Serialize(metrics->registry->Collect()); });
    if (!http.ok()) return http.status();
    impl->http = std::move(http).value();
  }
  return std::unique_ptr<WorkerMetrics>(new WorkerMetrics(std::move(impl)));
}

void WorkerMetrics::RecordJob(absl::StatusCode code, double seconds, int64_t sampler_steps) {
  impl_->jobs.Add({{"status", absl::StatusCodeToString(code)}}).Increment();
  if (code == absl::StatusCode::kOk) {
    impl_->job_duration.Observe(seconds);
    impl_->sampler_steps.Increment(static_cast<double>(sampler_steps));
  }
}

void WorkerMetrics::SetBusySlots(int busy_slots) { impl_->busy_slots.Set(busy_slots); }

void WorkerMetrics::RecordCheckpointFetch(std::string_view result) {
  impl_->fetches.Add({{"result", std::string(result)}}).Increment();
}

std::string WorkerMetrics::TextSnapshot() const {
  return prometheus::TextSerializer().Serialize(impl_->registry->Collect());
}

int WorkerMetrics::listening_port() const {
  return impl_->http == nullptr ? 0 : impl_->http->port();
}

}  // namespace rtdiff
