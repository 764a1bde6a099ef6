#include "server/job_scheduler.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"
#include "common/rpc/job_assignment.h"
#include "common/rpc/job_messages.h"
#include "common/rpc/wire_format.h"
#include "common/synthesis/job_contract.h"

namespace rtdiff::server {
namespace {

// Bytes of one transition: 2·obs + action + reward floats and two flag bytes.
int64_t RowBytes(int64_t obs_dim, int64_t action_dim) {
  return static_cast<int64_t>(sizeof(float)) * (2 * obs_dim + action_dim + 1) + 2;
}

// Bytes `batch` holds: its rows and its trajectory records.
int64_t BatchBytes(const TransitionBatch& batch) {
  return batch.size() * RowBytes(batch.observations.cols, batch.actions.cols) +
         static_cast<int64_t>(batch.trajectories.size() * sizeof(TrajectoryRecord));
}

absl::StatusCode WorkerCode(int32_t code) {
  if (code <= 0 || code > static_cast<int32_t>(absl::StatusCode::kUnauthenticated)) {
    return absl::StatusCode::kInternal;
  }
  return static_cast<absl::StatusCode>(code);
}

}  // namespace

int64_t JobBytesBound(const RequestSpec& spec) {
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  const int64_t row = RowBytes(spec.obs_dim, spec.action_dim);
  int64_t records = 0, rows = 0, row_bytes = 0, record_bytes = 0, total = 0;
  if (__builtin_mul_overflow(spec.options.states_per_job(), spec.options.noises_per_state(),
                             &records) ||
      __builtin_mul_overflow(records, spec.max_trajectory_length, &rows) ||
      __builtin_mul_overflow(rows, row, &row_bytes) ||
      __builtin_mul_overflow(records, static_cast<int64_t>(sizeof(TrajectoryRecord)),
                             &record_bytes) ||
      __builtin_add_overflow(row_bytes, record_bytes, &total)) {
    return kMax;
  }
  return total;
}

void JobScheduler::Effects::Run() {
  for (auto& [channel, message] : sends) channel->Send(std::move(message));
  for (const std::shared_ptr<RequestObserver>& observer : wakes) observer->OnOutputReady();
  for (auto& [channel, status] : closes) channel->Close(status);
}

absl::StatusOr<std::unique_ptr<JobScheduler>> JobScheduler::Create(JobSchedulerOptions options) {
  if (options.request_buffer_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("request_buffer_bytes must be >= 1, got ", options.request_buffer_bytes));
  }
  if (options.total_buffer_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("total_buffer_bytes must be >= 1, got ", options.total_buffer_bytes));
  }
  if (options.max_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_attempts must be >= 1, got ", options.max_attempts));
  }
  if (options.max_active_requests < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_active_requests must be >= 1, got ", options.max_active_requests));
  }
  if (options.max_barren_jobs < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_barren_jobs must be >= 1, got ", options.max_barren_jobs));
  }
  if (options.new_worker_slots < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("new_worker_slots must be >= 0, got ", options.new_worker_slots));
  }
  if (options.job_lease <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(
        absl::StrCat("job_lease must be > 0, got ", absl::FormatDuration(options.job_lease)));
  }
  if (!options.clock) return absl::InvalidArgumentError("clock must be set");
  return std::unique_ptr<JobScheduler>(new JobScheduler(std::move(options)));
}

JobScheduler::JobScheduler(JobSchedulerOptions options) : options_(std::move(options)) {
  request_id_prefix_ = options_.request_id_prefix;
  if (request_id_prefix_.empty()) {
    std::random_device random;
    request_id_prefix_ = absl::StrFormat("%08x", random());
  }
  absl::MutexLock lock(&mu_);
  no_workers_since_ = options_.clock();
}

// ---------------------------------------------------------------------------------------------
// Requests.

absl::StatusOr<std::string> JobScheduler::AddRequest(RequestSpec spec,
                                                     std::weak_ptr<RequestObserver> observer) {
  if (spec.num_transitions <= 0 || spec.max_transitions_per_job() <= 0 || spec.obs_dim <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "request spec needs num_transitions, K·n·L and obs_dim > 0, got ", spec.num_transitions,
        ", ", spec.max_transitions_per_job(), ", ", spec.obs_dim));
  }
  const int64_t job_bytes = JobBytesBound(spec);
  if (job_bytes > options_.request_buffer_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "options: one job of this request may hold ", job_bytes, " bytes (states_per_job · ",
        "noises_per_state · horizon = ", spec.max_transitions_per_job(),
        " transitions), more than the coordinator's per-request buffer of ",
        options_.request_buffer_bytes,
        " bytes (rtdiff-coordinator --request-buffer-mb); lower states_per_job or "
        "noises_per_state"));
  }
  Effects fx;
  std::string id;
  {
    absl::MutexLock lock(&mu_);
    if (!shutdown_.ok()) return shutdown_;
    if (!admission_.ok()) return admission_;
    if (workers_.empty()) {
      return absl::UnavailableError(
          "no worker is connected to the coordinator (start rtdiff-worker, or wait for the "
          "health status SERVING)");
    }
    if (static_cast<int64_t>(requests_.size()) >= options_.max_active_requests) {
      return absl::ResourceExhaustedError(absl::StrCat(
          requests_.size(), " requests are active, the limit (option `max_requests`) is ",
          options_.max_active_requests, "; retry later"));
    }
    const uint64_t seq = next_request_seq_++;
    id = absl::StrCat(request_id_prefix_, "-", seq);
    Request& r = requests_[seq];
    r.id = id;
    r.spec = std::move(spec);
    r.next_job = r.next_delivery = r.spec.first_job;
    r.delivered = r.spec.first_stream_offset;
    r.job_bytes_bound = job_bytes;
    r.observer = std::move(observer);
    r.started = options_.clock();
    r.summary.set_model(r.spec.model);
    request_seq_[id] = seq;
    spdlog::info("request {}: {} transitions of {} seed {} (K={} n={} steps={}{}{})", id,
                 r.spec.num_transitions, r.spec.model, r.spec.seed, r.spec.options.states_per_job(),
                 r.spec.options.noises_per_state(), r.spec.options.sampling_steps(),
                 r.spec.initial_states ? ", explicit initial states" : "",
                 r.spec.first_job > 0 || r.spec.first_stream_offset > 0
                     ? absl::StrCat(", resumed at job ", r.spec.first_job, " stream index ",
                                    r.spec.first_stream_offset)
                     : std::string());
    Advance(r, fx);
    AssignJobs(fx);
  }
  fx.Run();
  return id;
}

JobScheduler::Request* JobScheduler::FindRequest(const std::string& id) {
  const auto seq = request_seq_.find(id);
  if (seq == request_seq_.end()) return nullptr;
  return &requests_.at(seq->second);
}

RequestOutput JobScheduler::TakeOutput(const std::string& request_id) {
  Effects fx;
  RequestOutput out;
  {
    absl::MutexLock lock(&mu_);
    Request* r = FindRequest(request_id);
    if (r == nullptr) {
      out.kind = RequestOutput::Kind::kError;
      out.status = absl::CancelledError(absl::StrCat("request ", request_id, " is not active"));
      return out;
    }
    if (r->output_taken) {  // the previous output has been written: its bytes are free
      r->output_taken = false;
      Reserve(*r, -r->taken_bytes);
      r->taken_bytes = 0;
      AssignJobs(fx);
    }
    if (r->state == RequestState::kFailed) {
      out.kind = RequestOutput::Kind::kError;
      out.status = r->status;
    } else if (!r->outbox.empty()) {
      out = std::move(r->outbox.front());
      r->outbox.pop_front();
      r->taken_bytes = r->outbox_bytes.front();
      r->outbox_bytes.pop_front();
      r->output_taken = true;
    } else if (r->state == RequestState::kComplete && !r->summary_taken) {
      r->summary_taken = true;
      out.kind = RequestOutput::Kind::kSummary;
      out.summary = r->summary;
    }
  }
  fx.wakes.clear();  // nothing in here produces output; the caller is looking anyway
  fx.Run();
  return out;
}

void JobScheduler::CancelRequest(const std::string& request_id) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    Request* r = FindRequest(request_id);
    if (r == nullptr) return;
    if (r->state == RequestState::kActive) {
      spdlog::info("request {}: cancelled after {} of {} transitions", r->id, r->delivered,
                   r->spec.num_transitions);
    }
    CancelJobs(*r, fx);
    Reserve(*r, -r->reserved_bytes);
    const auto seq = request_seq_.find(request_id);
    requests_.erase(seq->second);
    request_seq_.erase(seq);
    AssignJobs(fx);
  }
  fx.wakes.clear();
  fx.Run();
}

void JobScheduler::Wake(Request& r, Effects& fx) {
  if (std::shared_ptr<RequestObserver> observer = r.observer.lock()) {
    fx.wakes.push_back(std::move(observer));
  }
}

// Delivers completed jobs in order.
void JobScheduler::Advance(Request& r, Effects& fx) {
  while (r.state == RequestState::kActive) {
    const auto it = r.jobs.find(r.next_delivery);
    if (it == r.jobs.end() || it->second.state != JobState::kDone) break;
    Deliver(r, it->second, fx);
    r.jobs.erase(it);
    ++r.next_delivery;
    if (r.delivered >= r.spec.num_transitions) {
      Complete(r, fx);
    } else if (r.barren_run >= options_.max_barren_jobs) {
      Fail(r, BarrenJobsError(r.barren_run), fx);
    }
  }
  PublishGauges();
}

bool JobScheduler::MayCreateJob(const Request& r) const {
  if (r.state != RequestState::kActive) return false;
  // A pending job is expected to yield what this request's completed jobs yielded on average
  // (at least 1), or K·n·L before any completed. With OOD truncation a job yields far less than
  // K·n·L, and counting pending jobs at the maximum would keep only one or two in flight.
  const int64_t per_job =
      r.jobs_done == 0 ? r.spec.max_transitions_per_job()
                       : std::max<int64_t>(1, (r.yield_done + r.jobs_done - 1) / r.jobs_done);
  // Stop once the jobs in hand are expected to reach N (if they fall short, more follow).
  if (r.delivered + r.done_rows + r.unfinished_jobs * per_job >= r.spec.num_transitions) {
    return false;
  }
  if (r.reserved_bytes == 0) return true;  // one job always: nobody else can starve this one
  return r.job_bytes_bound <= options_.request_buffer_bytes - r.reserved_bytes &&
         r.job_bytes_bound <= options_.total_buffer_bytes - reserved_bytes_;
}

void JobScheduler::Reserve(Request& r, int64_t delta) {
  r.reserved_bytes += delta;
  reserved_bytes_ += delta;
  if (options_.metrics != nullptr) options_.metrics->SetBufferedBytes(reserved_bytes_);
}

void JobScheduler::Deliver(Request& r, Job& job, Effects& fx) {
  RequestOutput out;
  out.kind = RequestOutput::Kind::kBatch;
  out.job = job.index;
  out.stream_offset = r.delivered;
  const int64_t kept_rows = RowsKept(job.result.size(), r.delivered, r.spec.num_transitions);
  r.done_rows -= job.result.size();
  if (kept_rows == job.result.size()) {
    // Kept whole (Append would copy it unchanged: same rows, records from offset 0).
    out.batch = std::move(job.result);
  } else {
    out.batch = TransitionBatch::Empty(r.spec.obs_dim, r.spec.action_dim);
    out.batch.Append(job.result, kept_rows);
  }
  const int64_t kept = out.batch.size();
  r.delivered += kept;
  r.barren_run = kept == 0 ? r.barren_run + 1 : 0;

  v1::SynthesisSummary& s = r.summary;
  s.set_transitions(r.delivered);
  s.set_jobs(s.jobs() + 1);
  s.set_trajectories(s.trajectories() + static_cast<int64_t>(out.batch.trajectories.size()));
  auto* histogram = s.mutable_length_histogram();
  while (histogram->size() <= r.spec.max_trajectory_length) histogram->Add(0);
  for (const TrajectoryRecord& t : out.batch.trajectories) {
    if (t.cut_distance >= 0) s.set_truncated_trajectories(s.truncated_trajectories() + 1);
    while (histogram->size() <= t.length) histogram->Add(0);
    histogram->Set(static_cast<int>(t.length), histogram->Get(static_cast<int>(t.length)) + 1);
    if (options_.metrics != nullptr) options_.metrics->TrajectoryDelivered(t.length);
  }
  if (options_.metrics != nullptr) options_.metrics->TransitionsDelivered(kept);
  spdlog::debug("request {} job {}: delivered {} transitions (stream {}..{})", r.id, job.index,
                kept, out.stream_offset, r.delivered);
  const int64_t bytes = BatchBytes(out.batch);
  Reserve(r, bytes - job.reserved);
  job.reserved = 0;
  r.outbox.push_back(std::move(out));
  r.outbox_bytes.push_back(bytes);
  Wake(r, fx);
}

void JobScheduler::Complete(Request& r, Effects& fx) {
  CancelJobs(r, fx);  // speculative jobs past N
  r.state = RequestState::kComplete;
  r.summary.set_wall_seconds(absl::ToDoubleSeconds(options_.clock() - r.started));
  spdlog::info("request {}: complete, {} transitions from {} jobs ({} retried) in {:.3f} s", r.id,
               r.delivered, r.summary.jobs(), r.summary.jobs_retried(), r.summary.wall_seconds());
  Wake(r, fx);
}

void JobScheduler::Fail(Request& r, const absl::Status& status, Effects& fx) {
  if (r.state == RequestState::kFailed) return;
  CancelJobs(r, fx);
  r.outbox.clear();
  for (const int64_t bytes : r.outbox_bytes) Reserve(r, -bytes);
  r.outbox_bytes.clear();
  r.state = RequestState::kFailed;
  r.status = status;
  spdlog::warn("request {}: failed after {} of {} transitions: {}", r.id, r.delivered,
               r.spec.num_transitions, status.ToString());
  Wake(r, fx);
}

void JobScheduler::CancelJobs(Request& r, Effects& fx) {
  for (auto& [index, job] : r.jobs) {
    Reserve(r, -job.reserved);
    if (job.state != JobState::kRunning) continue;
    const auto worker = workers_.find(job.worker);
    if (worker != workers_.end()) {
      v1::CoordinatorMessage message;
      message.mutable_cancel()->set_job_id(job.attempt_id);
      fx.sends.emplace_back(worker->second.channel, std::move(message));
    }
    spdlog::debug("request {} job {}: cancelling attempt {}", r.id, index, job.attempt_id);
    EndAttempt(job.attempt_id);
    if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kCancelled);
  }
  r.jobs.clear();
  r.unfinished_jobs = 0;
  r.queued_jobs = 0;
  r.done_rows = 0;
  PublishGauges();
}

void JobScheduler::Retry(Request& r, Job& job, const absl::Status& why, Effects& fx, bool failed) {
  if (failed && ++job.failed_attempts >= options_.max_attempts) {
    Fail(r,
         absl::AbortedError(absl::StrCat("job ", job.index, " of request ", r.id, " failed ",
                                         job.failed_attempts, " attempts; last: ", why.message())),
         fx);
    return;
  }
  spdlog::warn("request {} job {}: attempt {} failed ({}); re-queued", r.id, job.index,
               job.attempt_id, why.ToString());
  job.state = JobState::kQueued;
  ++r.queued_jobs;
  job.result = TransitionBatch();
  r.summary.set_jobs_retried(r.summary.jobs_retried() + 1);
  if (options_.metrics != nullptr) options_.metrics->JobRetried();
  PublishGauges();
}

// ---------------------------------------------------------------------------------------------
// Placement.

void JobScheduler::AssignJobs(Effects& fx) {
  for (;;) {
    if (std::none_of(workers_.begin(), workers_.end(),
                     [](const auto& w) { return w.second.free_slots() > 0; })) {
      break;
    }
    // The next request (round-robin after the last one served) with a queued job.
    Request* request = nullptr;
    Job* job = nullptr;
    auto best = workers_.end();  // where `job` goes
    for (int pass = 0; pass < 2 && job == nullptr; ++pass) {
      auto it = pass == 0 ? requests_.upper_bound(round_robin_after_) : requests_.begin();
      const auto end = pass == 0 ? requests_.end() : requests_.upper_bound(round_robin_after_);
      for (; it != end && job == nullptr; ++it) {
        Request& r = it->second;
        if (r.state != RequestState::kActive) continue;
        for (auto& [index, candidate] : r.jobs) {  // a retry first, if it may go anywhere free
          if (r.queued_jobs == 0) break;
          if (candidate.state != JobState::kQueued) continue;
          best = PickWorker(candidate);
          if (best != workers_.end()) {
            job = &candidate;
            break;
          }
        }
        if (job == nullptr && MayCreateJob(r) && r.next_job >= kMaxJobIndex) {
          Fail(r,
               absl::FailedPreconditionError(
                   absl::StrCat("request ", r.id, " would need a job index >= ", kMaxJobIndex,
                                " (the most a request may have); ask for fewer transitions")),
               fx);
          continue;
        }
        if (job == nullptr && MayCreateJob(r)) {
          job = &r.jobs[r.next_job];
          job->index = r.next_job++;
          job->reserved = r.job_bytes_bound;
          ++r.unfinished_jobs;
          ++r.queued_jobs;
          Reserve(r, r.job_bytes_bound);
        }
        if (job != nullptr) {
          request = &r;
          round_robin_after_ = it->first;
        }
      }
    }
    if (job == nullptr) break;
    if (best == workers_.end()) best = PickWorker(*job);
    if (best == workers_.end()) break;  // a new job goes anywhere free: the slots are gone
    StartAttempt(*request, *job, best->first, best->second, fx);
  }
  PublishGauges();
}

std::map<WorkerSession, JobScheduler::Worker>::iterator JobScheduler::PickWorker(const Job& job) {
  // Whether a worker other than `job.avoid` can take jobs at all, free slot or not.
  const bool elsewhere = std::any_of(workers_.begin(), workers_.end(), [&](const auto& w) {
    return w.first != job.avoid && !w.second.draining &&
           w.second.usable_slots > static_cast<int>(w.second.abandoned.size());
  });
  auto best = workers_.end();
  for (auto it = workers_.begin(); it != workers_.end(); ++it) {
    if (it->second.free_slots() <= 0 || (elsewhere && it->first == job.avoid)) continue;
    if (best == workers_.end() || it->second.free_slots() > best->second.free_slots()) best = it;
  }
  return best;
}

void JobScheduler::StartAttempt(Request& r, Job& job, WorkerSession session, Worker& worker,
                                Effects& fx) {
  const std::string attempt_id = absl::StrCat(r.id, "/", job.index, "/", job.attempts_started + 1);
  JobAssignmentSource source;
  source.job_id = attempt_id;
  source.request_id = r.id;
  source.model = r.spec.model;
  source.checkpoint_digest = r.spec.checkpoint_digest;
  source.job_index = job.index;
  source.request_seed = r.spec.seed;
  source.options = &r.spec.options;
  source.initial_states = r.spec.initial_states ? &*r.spec.initial_states : nullptr;
  absl::StatusOr<v1::JobAssignment> assignment = EncodeJobAssignment(source);
  if (!assignment.ok()) {  // admission refuses whatever could get here
    Fail(r,
         absl::InternalError(absl::StrCat("job ", job.index, ": ", assignment.status().message())),
         fx);
    return;
  }
  --r.queued_jobs;
  ++job.attempts_started;
  job.attempt_id = attempt_id;
  job.state = JobState::kRunning;
  job.worker = session;
  job.progressed = options_.clock();
  job.progress = 0;
  job.result = TransitionBatch::Empty(r.spec.obs_dim, r.spec.action_dim);
  attempts_[job.attempt_id] = {request_seq_.at(r.id), job.index, session};
  worker.running.insert(job.attempt_id);
  v1::CoordinatorMessage message;
  *message.mutable_job() = *std::move(assignment);
  fx.sends.emplace_back(worker.channel, std::move(message));
  spdlog::debug("request {} job {}: attempt {} on worker {}", r.id, job.index, job.attempt_id,
                worker.name);
}

bool JobScheduler::HoldsCheckpoint(WorkerSession session, const std::string& digest) const {
  absl::MutexLock lock(&mu_);
  const auto worker = workers_.find(session);
  if (worker == workers_.end()) return false;
  for (const std::string& attempt : worker->second.running) {
    const auto ref = attempts_.find(attempt);
    if (ref == attempts_.end()) continue;
    const auto request = requests_.find(ref->second.request_seq);
    if (request != requests_.end() && request->second.spec.checkpoint_digest == digest) {
      return true;
    }
  }
  return false;
}

void JobScheduler::EndAttempt(const std::string& attempt_id) {
  const auto it = attempts_.find(attempt_id);
  if (it == attempts_.end()) return;
  const auto worker = workers_.find(it->second.worker);
  if (worker != workers_.end()) worker->second.running.erase(attempt_id);
  attempts_.erase(it);
}

JobScheduler::Job* JobScheduler::LiveAttempt(WorkerSession session, const std::string& attempt_id,
                                             Request** request) {
  const auto it = attempts_.find(attempt_id);
  if (it == attempts_.end()) {
    spdlog::debug("ignoring a message for attempt {}: not current (cancelled or superseded)",
                  attempt_id);
    return nullptr;
  }
  if (it->second.worker != session) {
    spdlog::warn("ignoring a message for attempt {} from a worker it was not assigned to",
                 attempt_id);
    return nullptr;
  }
  Request& r = requests_.at(it->second.request_seq);
  *request = &r;
  return &r.jobs.at(it->second.job);
}

void JobScheduler::PublishGauges() {
  if (options_.metrics == nullptr) return;
  // Retries waiting for a slot, and one per request that would start a new job if it had one.
  int64_t queued = 0;
  for (const auto& [seq, r] : requests_) {
    queued += r.queued_jobs > 0 ? r.queued_jobs : MayCreateJob(r);
  }
  options_.metrics->SetQueueDepth(queued);
  options_.metrics->SetActiveRequests(static_cast<int64_t>(requests_.size()));
}

// ---------------------------------------------------------------------------------------------
// Workers.

void JobScheduler::AddWorker(WorkerSession session, const std::string& name, int slots,
                             std::shared_ptr<WorkerChannel> channel) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    Worker& w = workers_[session];
    w.name = name;
    w.slots = std::max(slots, 1);
    w.usable_slots =
        options_.new_worker_slots > 0 ? std::min(w.slots, options_.new_worker_slots) : w.slots;
    w.channel = std::move(channel);
    AssignJobs(fx);
  }
  fx.Run();
}

void JobScheduler::RemoveWorker(WorkerSession session, const std::string& reason) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    const auto it = workers_.find(session);
    if (it == workers_.end()) return;
    const std::string name = it->second.name;
    const std::set<std::string> running = it->second.running;
    for (const std::string& attempt_id : running) {
      const auto live = attempts_.find(attempt_id);
      if (live == attempts_.end()) continue;  // cancelled by a request failing in this loop
      const AttemptRef ref = live->second;
      EndAttempt(attempt_id);
      if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kLost);
      Request& r = requests_.at(ref.request_seq);
      Job& job = r.jobs.at(ref.job);
      // A draining worker was leaving: not the job's fault.
      Retry(r, job, absl::UnavailableError(absl::StrCat("worker ", name, " lost: ", reason)), fx,
            /*failed=*/!it->second.draining);
    }
    workers_.erase(it);
    if (workers_.empty()) no_workers_since_ = options_.clock();
    AssignJobs(fx);
  }
  fx.Run();
}

void JobScheduler::OnResult(WorkerSession session, const v1::JobResultChunk& chunk) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    Request* r = nullptr;
    if (Job* job = LiveAttempt(session, chunk.job_id(), &r); job != nullptr) {
      AcceptChunk(session, *r, *job, chunk, fx);
    } else if (chunk.last()) {
      ForgetAbandoned(session, chunk.job_id());
    }
    AssignJobs(fx);
  }
  fx.Run();
}

void JobScheduler::AcceptChunk(WorkerSession session, Request& r, Job& job,
                               const v1::JobResultChunk& chunk, Effects& fx) {
  job.progressed = options_.clock();
  const absl::Status status =
      AppendJobResultChunk(chunk, r.spec.job_shape(), r.spec.seed, job.index, &job.result);
  if (!status.ok()) {
    EndAttempt(chunk.job_id());
    if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kFailed);
    job.avoid = session;
    const std::string why = absl::StrCat("malformed result: ", status.message());
    Worker& worker = workers_.at(session);
    spdlog::warn("worker {}: {}; disconnecting it", worker.name, why);
    fx.closes.emplace_back(worker.channel,
                           absl::InvalidArgumentError(absl::StrCat("disconnected: ", why)));
    Retry(r, job, absl::InvalidArgumentError(why), fx);
  } else if (chunk.last()) {
    EndAttempt(chunk.job_id());
    Worker& worker = workers_.at(session);
    worker.usable_slots = std::min(worker.slots, worker.usable_slots + 1);
    job.state = JobState::kDone;
    --r.unfinished_jobs;
    r.done_rows += job.result.size();
    const int64_t bytes = BatchBytes(job.result);
    Reserve(r, bytes - job.reserved);
    job.reserved = bytes;
    job.sampler_steps = chunk.sampler_steps();
    ++r.jobs_done;
    r.yield_done += job.result.size();
    if (options_.metrics != nullptr) {
      options_.metrics->JobEnded(JobOutcome::kCompleted);
      options_.metrics->SamplerSteps(chunk.sampler_steps());
    }
    spdlog::debug("request {} job {}: attempt {} done, {} transitions in {:.3f} s", r.id, job.index,
                  chunk.job_id(), job.result.size(), chunk.seconds());
    Advance(r, fx);
  }
}

void JobScheduler::OnFailure(WorkerSession session, const v1::JobFailure& failure) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    Request* r = nullptr;
    if (Job* job = LiveAttempt(session, failure.job_id(), &r); job != nullptr) {
      FailAttempt(session, *r, *job, failure, fx);
    } else {
      ForgetAbandoned(session, failure.job_id());
    }
    AssignJobs(fx);
  }
  fx.Run();
}

void JobScheduler::FailAttempt(WorkerSession session, Request& r, Job& job,
                               const v1::JobFailure& failure, Effects& fx) {
  EndAttempt(failure.job_id());
  const absl::Status status(WorkerCode(failure.code()), failure.message());
  if (workers_.at(session).draining && (failure.retryable() || absl::IsCancelled(status))) {
    // Handed back by a worker shutting down: not the job's fault, not a failed attempt.
    if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kLost);
    job.avoid = session;
    Retry(r, job,
          absl::UnavailableError(
              absl::StrCat("handed back by draining worker ", workers_.at(session).name)),
          fx, /*failed=*/false);
    return;
  }
  if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kFailed);
  // CANCELLED for an attempt that is still current: the coordinator did not ask for it (its
  // own cancels end the attempt first), so the worker dropped the job, e.g. while stopping.
  if (failure.retryable() || absl::IsCancelled(status)) {
    job.avoid = session;
    Retry(r, job, status, fx);
  } else {
    Fail(r,
         absl::Status(status.code(),
                      absl::StrCat("job ", job.index, " of request ", r.id, " failed on worker ",
                                   workers_.at(session).name, ": ", failure.message())),
         fx);
  }
}

void JobScheduler::OnHeartbeat(WorkerSession session, const v1::Heartbeat& heartbeat) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    const auto worker = workers_.find(session);
    if (worker == workers_.end()) return;
    std::set<std::string> listed;
    for (const v1::JobProgress& p : heartbeat.jobs()) {
      listed.insert(p.job_id());
      const auto live = attempts_.find(p.job_id());
      if (live == attempts_.end() || live->second.worker != session) continue;
      Job& job = requests_.at(live->second.request_seq).jobs.at(live->second.job);
      if (p.progress() > job.progress) {
        job.progress = p.progress();
        job.progressed = options_.clock();
      }
    }
    // Abandoned attempts the worker no longer holds have ended there: their slots are free.
    std::set<std::string>& abandoned = worker->second.abandoned;
    const size_t before = abandoned.size();
    for (auto it = abandoned.begin(); it != abandoned.end();) {
      it = listed.count(*it) > 0 ? std::next(it) : abandoned.erase(it);
    }
    if (abandoned.size() == before) return;
    AssignJobs(fx);
  }
  fx.Run();
}

void JobScheduler::DrainWorker(WorkerSession session) {
  absl::MutexLock lock(&mu_);
  const auto worker = workers_.find(session);
  if (worker == workers_.end() || worker->second.draining) return;
  worker->second.draining = true;
  spdlog::info("worker {}: draining; {} jobs running there", worker->second.name,
               worker->second.running.size());
}

void JobScheduler::ForgetAbandoned(WorkerSession session, const std::string& attempt_id) {
  const auto worker = workers_.find(session);
  if (worker != workers_.end()) worker->second.abandoned.erase(attempt_id);
}

// ---------------------------------------------------------------------------------------------
// Housekeeping.

void JobScheduler::Tick() {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    ExpireLeases(fx);
    if (workers_.empty() && options_.clock() - no_workers_since_ >= options_.no_worker_timeout) {
      for (auto& [seq, r] : requests_) {
        if (r.state != RequestState::kActive) continue;
        Fail(r,
             absl::UnavailableError(absl::StrCat("no worker has been connected for ",
                                                 absl::FormatDuration(options_.no_worker_timeout),
                                                 "; ", r.delivered, " of ", r.spec.num_transitions,
                                                 " transitions were delivered")),
             fx);
      }
    }
  }
  fx.Run();
}

void JobScheduler::ExpireLeases(Effects& fx) {
  const absl::Time now = options_.clock();
  std::vector<std::string> expired;
  for (const auto& [id, ref] : attempts_) {
    const Job& job = requests_.at(ref.request_seq).jobs.at(ref.job);
    if (now - job.progressed >= options_.job_lease) expired.push_back(id);
  }
  for (const std::string& id : expired) {
    const auto live = attempts_.find(id);
    if (live == attempts_.end()) continue;  // its request failed on an earlier expiry
    const AttemptRef ref = live->second;
    Request& r = requests_.at(ref.request_seq);
    Job& job = r.jobs.at(ref.job);
    Worker& worker = workers_.at(ref.worker);
    v1::CoordinatorMessage message;
    message.mutable_cancel()->set_job_id(id);
    fx.sends.emplace_back(worker.channel, std::move(message));
    EndAttempt(id);
    worker.abandoned.insert(id);  // its slot stays busy until the worker lets go of it
    if (options_.metrics != nullptr) options_.metrics->JobEnded(JobOutcome::kExpired);
    job.avoid = ref.worker;
    Retry(r, job,
          absl::DeadlineExceededError(absl::StrCat("no progress for ",
                                                   absl::FormatDuration(options_.job_lease),
                                                   " on worker ", worker.name)),
          fx);
  }
  if (!expired.empty()) AssignJobs(fx);
}

void JobScheduler::Shutdown(const absl::Status& status) {
  Effects fx;
  {
    absl::MutexLock lock(&mu_);
    shutdown_ = status;
    for (auto& [seq, r] : requests_) {
      if (r.state == RequestState::kActive) Fail(r, status, fx);
    }
  }
  fx.Run();
}

void JobScheduler::StopAdmitting(const absl::Status& status) {
  absl::MutexLock lock(&mu_);
  admission_ = status;
}

JobScheduler::Stats JobScheduler::GetStats() const {
  absl::MutexLock lock(&mu_);
  Stats stats;
  stats.requests = static_cast<int64_t>(requests_.size());
  stats.workers = static_cast<int64_t>(workers_.size());
  stats.buffered_bytes = reserved_bytes_;
  for (const auto& [session, worker] : workers_) {
    stats.abandoned_jobs += static_cast<int64_t>(worker.abandoned.size());
  }
  for (const auto& [seq, r] : requests_) {
    for (const auto& [index, job] : r.jobs) {
      stats.queued_jobs += job.state == JobState::kQueued;
      stats.running_jobs += job.state == JobState::kRunning;
    }
  }
  return stats;
}

}  // namespace rtdiff::server
