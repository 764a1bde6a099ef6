#include "worker/job_runner.h"

#include <pthread.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstring>
#include <exception>

#include "absl/strings/str_cat.h"
#include "common/synthesis/job_contract.h"
#include "common/synthesis/synthesis_options.h"

namespace rtdiff {

struct JobRunner::Job {
  JobSpec spec;
  JobDoneCallback done;
  std::atomic<bool> cancel{false};
  std::atomic<bool> ready{false};      // the synthesizer is loaded
  std::atomic<int64_t> steps_done{0};  // Heun steps
};

absl::Status SelectJobStates(const JobSpec& spec, FloatMatrix* states,
                             std::vector<uint8_t>* terminal) {
  const FloatMatrix& all = spec.initial_states;
  if (all.rows <= 0 || all.cols <= 0 ||
      all.data.size() != static_cast<size_t>(all.rows * all.cols)) {
    return absl::InvalidArgumentError(absl::StrCat("initial_states: ", all.data.size(),
                                                   " values do not fill [", all.rows, ", ",
                                                   all.cols, "]"));
  }
  if (!spec.initial_terminal.empty() &&
      spec.initial_terminal.size() != static_cast<size_t>(all.rows)) {
    return absl::InvalidArgumentError(absl::StrCat("initial_states.terminal has ",
                                                   spec.initial_terminal.size(),
                                                   " flags, expected 0 or ", all.rows));
  }
  const int64_t k = spec.options.states_per_job;
  *states = FloatMatrix(k, all.cols);
  terminal->assign(static_cast<size_t>(k), 0);
  for (int64_t i = 0; i < k; ++i) {
    absl::StatusOr<int64_t> row = JobInitialStateRow(spec.job_index, k, i, all.rows);
    if (!row.ok()) return row.status();
    std::memcpy(states->row(i), all.row(*row), sizeof(float) * all.cols);
    if (!spec.initial_terminal.empty()) (*terminal)[i] = spec.initial_terminal[*row] != 0;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<JobRunner>> JobRunner::Create(const Options& options,
                                                             SynthesizerSource source) {
  if (options.slots < 1 || options.slots > 256) {
    return absl::InvalidArgumentError(
        absl::StrCat("slots must be in [1, 256], got ", options.slots));
  }
  if (options.max_queued_jobs < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_queued_jobs must be >= 0, got ", options.max_queued_jobs));
  }
  if (!source) return absl::InvalidArgumentError("no synthesizer source");
  return std::unique_ptr<JobRunner>(new JobRunner(options, std::move(source)));
}

JobRunner::JobRunner(const Options& options, SynthesizerSource source)
    : options_(options), source_(std::move(source)) {
  threads_.reserve(static_cast<size_t>(options_.slots));
  for (int i = 0; i < options_.slots; ++i) threads_.emplace_back([this] { PoolLoop(); });
}

JobRunner::~JobRunner() { Shutdown(); }

absl::Status JobRunner::Submit(JobSpec spec, JobDoneCallback done) {
  absl::MutexLock lock(&mu_);
  if (stopping_) return absl::FailedPreconditionError("the job runner is shut down");
  if (jobs_.contains(spec.job_id)) {
    return absl::AlreadyExistsError(absl::StrCat("job ", spec.job_id, " is already running"));
  }
  if (static_cast<int64_t>(jobs_.size()) >=
      static_cast<int64_t>(options_.slots) + options_.max_queued_jobs) {
    return absl::ResourceExhaustedError(absl::StrCat("job ", spec.job_id, ": ", queue_.size(),
                                                     " jobs are already waiting for ",
                                                     options_.slots, " slots"));
  }
  auto job = std::make_shared<Job>();
  job->spec = std::move(spec);
  job->done = std::move(done);
  jobs_[job->spec.job_id] = job;
  queue_.push_back(std::move(job));
  return absl::OkStatus();
}

bool JobRunner::Cancel(const std::string& job_id) {
  std::vector<std::shared_ptr<Job>> queued;
  {
    absl::MutexLock lock(&mu_);
    auto it = jobs_.find(job_id);
    if (it == jobs_.end()) return false;
    it->second->cancel.store(true);
    queued = TakeQueued(&job_id);
  }
  CompleteCancelled(queued);
  return true;
}

void JobRunner::CancelAll() {
  std::vector<std::shared_ptr<Job>> queued;
  {
    absl::MutexLock lock(&mu_);
    for (auto& [id, job] : jobs_) job->cancel.store(true);
    queued = TakeQueued(nullptr);
  }
  CompleteCancelled(queued);
}

std::vector<JobRunner::Progress> JobRunner::JobsProgress() const {
  absl::MutexLock lock(&mu_);
  std::vector<Progress> progress;
  progress.reserve(jobs_.size());
  for (const auto& [id, job] : jobs_) {
    progress.push_back({id, (job->ready.load() ? 1 : 0) + job->steps_done.load()});
  }
  return progress;
}

int JobRunner::CancelQueued() {
  std::vector<std::shared_ptr<Job>> queued;
  {
    absl::MutexLock lock(&mu_);
    queued = TakeQueued(nullptr);
  }
  CompleteCancelled(queued);
  return static_cast<int>(queued.size());
}

bool JobRunner::WaitIdle(absl::Duration timeout) {
  absl::MutexLock lock(&mu_);
  return mu_.AwaitWithTimeout(absl::Condition(this, &JobRunner::Idle), timeout);
}

int JobRunner::busy_slots() const {
  absl::MutexLock lock(&mu_);
  return running_;
}

void JobRunner::Shutdown() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  CancelAll();
  absl::MutexLock join_lock(&join_mu_);
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
}

bool JobRunner::HasWorkOrStopping() const { return stopping_ || !queue_.empty(); }
bool JobRunner::Idle() const { return jobs_.empty() && completing_ == 0; }

std::vector<std::shared_ptr<JobRunner::Job>> JobRunner::TakeQueued(const std::string* job_id) {
  std::vector<std::shared_ptr<Job>> taken;
  for (auto it = queue_.begin(); it != queue_.end();) {
    if (job_id == nullptr || (*it)->spec.job_id == *job_id) {
      jobs_.erase((*it)->spec.job_id);
      taken.push_back(std::move(*it));
      it = queue_.erase(it);
    } else {
      ++it;
    }
  }
  return taken;
}

void JobRunner::CompleteCancelled(const std::vector<std::shared_ptr<Job>>& jobs) {
  for (const std::shared_ptr<Job>& job : jobs) {
    spdlog::info("job {} (request {}): cancelled before it started", job->spec.job_id,
                 job->spec.request_id);
    if (options_.metrics != nullptr)
      options_.metrics->RecordJob(absl::StatusCode::kCancelled, 0, 0);
    JobOutcome outcome;
    outcome.batch = absl::CancelledError(absl::StrCat("job ", job->spec.job_id, " was cancelled"));
    job->done(job->spec, std::move(outcome));
  }
}

void JobRunner::PoolLoop() {
  // Named for top -H, gdb and the fault tests (which find and stop this thread).
  pthread_setname_np(pthread_self(), "rtdiff-job");
  while (true) {
    std::shared_ptr<Job> job;
    {
      absl::MutexLock lock(&mu_, absl::Condition(this, &JobRunner::HasWorkOrStopping));
      if (queue_.empty()) return;  // stopping, and nothing left to run
      job = std::move(queue_.front());
      queue_.pop_front();
      ++running_;
      if (options_.metrics != nullptr) options_.metrics->SetBusySlots(running_);
    }
    JobOutcome outcome = Execute(*job);
    {
      absl::MutexLock lock(&mu_);
      jobs_.erase(job->spec.job_id);
      --running_;
      ++completing_;
      if (options_.metrics != nullptr) options_.metrics->SetBusySlots(running_);
    }
    if (options_.metrics != nullptr) {
      options_.metrics->RecordJob(outcome.batch.status().code(), outcome.seconds,
                                  outcome.sampler_steps);
    }
    job->done(job->spec, std::move(outcome));
    absl::MutexLock lock(&mu_);
    --completing_;
  }
}

JobOutcome JobRunner::Execute(Job& job) {
  const JobSpec& spec = job.spec;
  JobOutcome outcome;
  auto cancelled = [&] {
    return absl::CancelledError(absl::StrCat("job ", spec.job_id, " was cancelled"));
  };
  try {
    absl::StatusOr<std::shared_ptr<const Synthesizer>> synthesizer = source_(spec);
    if (!synthesizer.ok()) {
      outcome.batch = synthesizer.status();
    } else if (job.cancel.load()) {
      outcome.batch = cancelled();
    } else {
      job.ready.store(true);
      const auto start = std::chrono::steady_clock::now();
      if (spec.initial_states.rows > 0) {
        FloatMatrix states;
        std::vector<uint8_t> terminal;
        absl::Status selected = SelectJobStates(spec, &states, &terminal);
        if (selected.ok()) {
          outcome.batch =
              (*synthesizer)
                  ->RunJobFromStates(JobSeed(spec.request_seed, spec.job_index), spec.job_index,
                                     states, terminal, &job.cancel, &job.steps_done);
        } else {
          outcome.batch = selected;
        }
      } else {
        outcome.batch =
            (*synthesizer)->RunJob(spec.request_seed, spec.job_index, &job.cancel, &job.steps_done);
      }
      outcome.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (outcome.batch.ok()) {
        const int64_t steps = (*synthesizer)->options().sampling_steps;
        outcome.sampler_steps =
            steps > 0 ? steps : (*synthesizer)->model().spec().edm.sampling_steps;
      }
    }
  } catch (const std::exception& e) {
    outcome.batch = absl::InternalError(absl::StrCat("job ", spec.job_id, ": ", e.what()));
  }
  if (outcome.batch.ok()) {
    spdlog::info("job {} (request {}): {} transitions, {} steps, {:.3f} s", spec.job_id,
                 spec.request_id, outcome.batch->size(), outcome.sampler_steps, outcome.seconds);
  } else {
    spdlog::log(outcome.batch.status().code() == absl::StatusCode::kCancelled ? spdlog::level::info
                                                                              : spdlog::level::warn,
                "job {} (request {}): {}", spec.job_id, spec.request_id,
                outcome.batch.status().ToString());
  }
  return outcome;
}

}  // namespace rtdiff
