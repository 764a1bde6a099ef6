// The whole path a SynthesizeRequest takes before a worker sees it: admission (MakeRequestSpec),
// the scheduler creating and placing its jobs on a 4-slot worker, each job's assignment encoded
// and decoded as the worker does, and a few rounds of empty results so later jobs are created.
// Any message that parses must give INVALID_ARGUMENT / FAILED_PRECONDITION naming the field, or
// assignments whose job indices are in range and whose every initial state is the request's row
// (job·K + i) mod rows, value for value: never a crash, an overflow or a row from outside the
// request (which is how a resume at job 2^63 − 2 read the coordinator's heap).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "common/rpc/job_assignment.h"
#include "common/synthesis/job_contract.h"
#include "rtdiff/v1/synthesis.pb.h"
#include "rtdiff/v1/worker.pb.h"
#include "server/job_scheduler.h"
#include "server/model_repository.h"
#include "server/synthesis_request.h"

namespace {

using rtdiff::server::JobScheduler;

class RecordingChannel : public rtdiff::server::WorkerChannel {
 public:
  void Send(rtdiff::v1::CoordinatorMessage message) override {
    absl::MutexLock lock(&mu_);
    if (message.has_job()) jobs_.push_back(std::move(*message.mutable_job()));
  }
  void Close(const absl::Status&) override {}
  std::vector<rtdiff::v1::JobAssignment> Take() {
    absl::MutexLock lock(&mu_);
    return std::move(jobs_);
  }

 private:
  absl::Mutex mu_;
  std::vector<rtdiff::v1::JobAssignment> jobs_;
};

class NullObserver : public rtdiff::server::RequestObserver {
 public:
  void OnOutputReady() override {}
};

const rtdiff::server::ModelEntry& Model() {
  static const rtdiff::server::ModelEntry* model = [] {
    auto* m = new rtdiff::server::ModelEntry();
    m->info.set_name("umaze");
    m->info.set_version("1");
    m->info.set_env_name("maze2d-umaze");
    m->info.set_direction("reverse");
    m->info.set_horizon(32);
    m->info.set_obs_dim(4);
    m->info.set_action_dim(2);
    m->info.set_has_ood_detector(true);
    m->info.set_digest("00");
    return m;
  }();
  return *model;
}

// Traps unless `a` is a valid assignment of `spec` whose states are the request's rows.
void CheckAssignment(const rtdiff::v1::JobAssignment& a, const rtdiff::server::RequestSpec& spec) {
  absl::StatusOr<rtdiff::JobSpec> job = rtdiff::DecodeJobAssignment(a);
  if (!job.ok()) __builtin_trap();
  if (job->job_index < spec.first_job || job->job_index >= rtdiff::kMaxJobIndex) __builtin_trap();
  if (!spec.initial_states) {
    if (job->initial_states.rows != 0) __builtin_trap();
    return;
  }
  const rtdiff::v1::InitialStates& all = *spec.initial_states;
  const int64_t k = spec.options.states_per_job(), ds = all.obs_dim();
  if (job->initial_states.rows != k || job->initial_states.cols != ds) __builtin_trap();
  for (int64_t i = 0; i < k; ++i) {
    absl::StatusOr<int64_t> row = rtdiff::JobInitialStateRow(job->job_index, k, i, all.rows());
    if (!row.ok() || *row < 0 || *row >= all.rows()) __builtin_trap();
    for (int64_t c = 0; c < ds; ++c) {
      const float expected = all.values(static_cast<int>(*row * ds + c));
      const float got = job->initial_states.row(i)[c];
      if (std::memcmp(&expected, &got, sizeof(float)) != 0) __builtin_trap();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rtdiff::v1::SynthesizeRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  absl::StatusOr<rtdiff::server::RequestSpec> spec =
      rtdiff::server::MakeRequestSpec(request, Model());
  if (!spec.ok()) return 0;
  const rtdiff::server::RequestSpec admitted = *spec;

  rtdiff::server::JobSchedulerOptions options;
  options.request_id_prefix = "r";
  options.max_barren_jobs = 6;
  absl::StatusOr<std::unique_ptr<JobScheduler>> scheduler = JobScheduler::Create(options);
  if (!scheduler.ok()) __builtin_trap();
  auto channel = std::make_shared<RecordingChannel>();
  (*scheduler)->AddWorker(1, "fuzz", 4, channel);
  auto observer = std::make_shared<NullObserver>();
  absl::StatusOr<std::string> id = (*scheduler)->AddRequest(*std::move(spec), observer);
  if (!id.ok()) return 0;  // e.g. one job would exceed the request buffer
  for (int round = 0; round < 4; ++round) {
    std::vector<rtdiff::v1::JobAssignment> jobs = channel->Take();
    if (jobs.empty()) break;
    for (const rtdiff::v1::JobAssignment& a : jobs) {
      CheckAssignment(a, admitted);
      rtdiff::v1::JobResultChunk empty;  // a complete job that yielded nothing
      empty.set_job_id(a.job_id());
      empty.set_last(true);
      (*scheduler)->OnResult(1, empty);
    }
  }
  (*scheduler)->CancelRequest(*id);
  return 0;
}
