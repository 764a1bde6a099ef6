// JobRunner: the worker's pool of `slots` threads that run synthesis jobs (docs/protocol.md).
// Sampling only ever runs on these threads, never on a gRPC thread.
//
// Each job owns a cancel flag. Cancel(job_id) sets it; the sampler checks it before every Heun
// step, so a running job stops within one sampling step and completes with CANCELLED. A job that
// had not started yet is completed with CANCELLED at once.
//
// A job with explicit initial states runs Synthesizer::RunJobFromStates(JobSeed(request_seed,
// job_index), job_index, its K states, …); otherwise Synthesizer::RunJob(request_seed, job_index),
// so its output equals what the in-process synthesizer gives for the same job, bit for bit, on
// the same thread configuration.
//
// Thread-safety: every method may be called concurrently. Completion callbacks run on a pool
// thread, or on the thread calling Cancel/CancelAll/Shutdown for a job that had not started; they
// must not call back into the runner's Shutdown or destructor.
#ifndef RTDIFF_WORKER_JOB_RUNNER_H_
#define RTDIFF_WORKER_JOB_RUNNER_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/rpc/job_assignment.h"
#include "common/synthesis/job_contract.h"
#include "common/synthesis/synthesizer.h"
#include "worker/worker_metrics.h"

namespace rtdiff {

// The synthesizer for a job: the checkpoint `spec.checkpoint_digest` with `spec.options`,
// fetched and loaded as needed (CheckpointCache::GetSynthesizer). Called on pool threads.
using SynthesizerSource =
    std::function<absl::StatusOr<std::shared_ptr<const Synthesizer>>(const JobSpec& spec)>;

// Called exactly once per accepted job.
using JobDoneCallback = std::function<void(const JobSpec& spec, JobOutcome outcome)>;

// The K initial states of `spec`'s job (see JobSpec::initial_states). INVALID_ARGUMENT when the
// array is inconsistent (terminal flags neither empty nor one per row).
[[nodiscard]] absl::Status SelectJobStates(const JobSpec& spec, FloatMatrix* states,
                                           std::vector<uint8_t>* terminal);

class JobRunner {
 public:
  struct Options {
    int slots = 1;                     // pool threads = jobs running at once; 1..256
    int max_queued_jobs = 256;         // accepted jobs not yet running; >= 0
    WorkerMetrics* metrics = nullptr;  // optional, not owned; must outlive the runner
  };

  // INVALID_ARGUMENT naming the field when an option is out of range or `source` is empty.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<JobRunner>> Create(const Options& options,
                                                                         SynthesizerSource source);
  // Shutdown().
  ~JobRunner();
  JobRunner(const JobRunner&) = delete;
  JobRunner& operator=(const JobRunner&) = delete;

  // Queues a job; `done` is called once when it finishes, fails or is cancelled. Without calling
  // `done`: ALREADY_EXISTS when a job with this id is queued or running, RESOURCE_EXHAUSTED when
  // max_queued_jobs are waiting, FAILED_PRECONDITION after Shutdown.
  [[nodiscard]] absl::Status Submit(JobSpec spec, JobDoneCallback done);

  // Cancels one job (see the top of this file). False when no such job is queued or running
  // (e.g. it has already completed).
  bool Cancel(const std::string& job_id);
  // Cancels every queued and running job.
  void CancelAll();
  // Cancels the jobs that have not started (completed with CANCELLED at once); returns how many.
  int CancelQueued();
  // Waits until no job is queued or running and every `done` callback has returned; false when
  // `timeout` passed first.
  bool WaitIdle(absl::Duration timeout);
  // Jobs running now.
  int busy_slots() const;
  struct Progress {
    std::string job_id;
    // Grows while the job makes progress: 1 once its synthesizer (checkpoint) is ready, then +1
    // per Heun step; 0 while queued or loading.
    int64_t progress = 0;
  };
  // Every accepted job not yet completed (queued or running), in no particular order.
  std::vector<Progress> JobsProgress() const;
  int slots() const { return options_.slots; }

  // Cancels every job and joins the pool. Later Submits fail. Idempotent.
  void Shutdown();

 private:
  struct Job;
  JobRunner(const Options& options, SynthesizerSource source);
  void PoolLoop();
  JobOutcome Execute(Job& job);
  bool HasWorkOrStopping() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool Idle() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Removes the queued jobs (all, or the one with `job_id`) and returns them, for completion
  // with CANCELLED outside the lock.
  std::vector<std::shared_ptr<Job>> TakeQueued(const std::string* job_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void CompleteCancelled(const std::vector<std::shared_ptr<Job>>& jobs);

  const Options options_;
  const SynthesizerSource source_;
  mutable absl::Mutex mu_;
  std::deque<std::shared_ptr<Job>> queue_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, std::shared_ptr<Job>> jobs_ ABSL_GUARDED_BY(mu_);
  int running_ ABSL_GUARDED_BY(mu_) = 0;
  int completing_ ABSL_GUARDED_BY(mu_) = 0;  // finished jobs whose `done` is being called
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
  absl::Mutex join_mu_;  // serialises Shutdown's join
};

}  // namespace rtdiff

#endif  // RTDIFF_WORKER_JOB_RUNNER_H_
