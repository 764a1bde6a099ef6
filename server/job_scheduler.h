// JobScheduler: splits Synthesize requests into jobs, places them on worker slots, retries the
// jobs of lost workers, and hands each request its output in job order, cut to exactly N
// (docs/protocol.md). It knows nothing of gRPC: workers and requests are reached through the two
// small interfaces below, so tests drive it with direct calls.
//
// Per request:
//   - Jobs 0, 1, 2, … are created lazily, when a worker slot is free for them (see Placement),
//     and only while the jobs already created could still fall short of N: each unfinished job
//     counts at the mean yield of the request's completed jobs (at least 1), or at its maximum
//     K·n·L before any completed.
//   - Memory is bounded by bytes, not by job count. A job reserves its largest possible output
//     (JobBytesBound: K·n·L rows and K·n trajectory records) from creation until it is done, then
//     what it really holds, until its output has been written to the client (the TakeOutput()
//     after the one that returned it). A job is created only when the request's reservations
//     plus the new job's bound fit in `request_buffer_bytes` and all requests' reservations plus
//     the bound fit in `total_buffer_bytes` — except that a request holding nothing may always
//     start one job, so a reader that never reads cannot starve the others. Coordinator memory
//     for results is therefore at most total_buffer_bytes + max_active_requests ·
//     request_buffer_bytes in the worst case and total_buffer_bytes when requests are few; a
//     slow client slows only its own workers. A request one of whose jobs could exceed
//     request_buffer_bytes is refused at admission.
//   - A job attempt has the id "<request id>/<job index>/<attempt>" (attempts count from 1).
//   - A job's result is accepted only when complete (every JobResultChunk up to `last`); the
//     partial result of a lost worker is discarded and the job re-queued (any free slot: the lost
//     worker is gone; after a failed attempt on a worker that is still there, another worker —
//     see Placement). After
//     `max_attempts` attempts the request fails with ABORTED naming the job. A non-retryable
//     JobFailure fails the request with the worker's code and message (CANCELLED excepted: the
//     coordinator did not cancel that attempt, so it is retried).
//   - Messages for an attempt that is no longer current (cancelled, superseded, its worker
//     dropped, its lease expired) are ignored.
//   - Job leases: an attempt makes progress when its heartbeat progress count grows (see
//     OnHeartbeat) or a result chunk arrives. One without progress for `job_lease` (checked by
//     Tick()) is cancelled on its worker and re-queued for another worker, even though its
//     worker still heartbeats (a hung job thread). Its slot stays counted as busy — the thread
//     may really be stuck — until the worker stops listing the attempt in its heartbeats or
//     sends its (ignored) final message.
//   - A malformed result — arrays that disagree, more than K·n·L transitions or K·n trajectory
//     records, a NaN or infinite value, a terminal or timeout flag other than 0/1, trajectories
//     that do not tile the transitions — re-queues the job on another worker and disconnects the
//     worker that sent it (its other jobs are re-queued too when its stream closes).
//   - Completed jobs are delivered strictly in index order; the job that reaches N is cut with
//     TransitionBatch::Append, exactly as Synthesizer::Synthesize does, so the stream is the same
//     whichever workers ran which jobs. When N is reached the remaining jobs are cancelled on
//     their workers. `max_barren_jobs` consecutive jobs with no transition fail the request with
//     FAILED_PRECONDITION (as Synthesizer::Synthesize does).
//   - With no worker connected for `no_worker_timeout` (checked by Tick()), unfinished requests
//     fail with UNAVAILABLE.
// Placement: free slots go round-robin across requests in admission order, one job per request
// per turn (a queued retry that may go to a free slot first, else a new job if the request may
// create one), so concurrent requests share the slots equally whatever their N; each job goes to
// the worker with the most free slots. A new worker's slots count only as it earns them
// (JobSchedulerOptions::new_worker_slots). A retry does not go back to the worker of its failed
// attempt while another worker can take jobs: it waits for that worker's slot (a worker whose job
// thread hangs before it starts a job lets go of every expired attempt at once, and would
// otherwise be handed the same job until its attempts are spent); it goes back only when no other
// worker could run it. A cancelled attempt frees its slot at once (the worker stops it within one
// sampling step).
//
// Thread-safety: thread-safe; one internal mutex guards all state. Calls into WorkerChannel and
// RequestObserver are made after that mutex is released, so implementations may call back into
// the scheduler. TakeOutput() and CancelRequest() never call any RequestObserver, so a caller may
// hold its own lock across them.
#ifndef RTDIFF_SERVER_JOB_SCHEDULER_H_
#define RTDIFF_SERVER_JOB_SCHEDULER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/data/transition_batch.h"
#include "common/synthesis/job_contract.h"
#include "common/synthesis/synthesis_options.h"
#include "rtdiff/v1/worker.pb.h"
#include "server/metrics.h"

namespace rtdiff::server {

// A worker's registration: one per stream, never reused.
using WorkerSession = uint64_t;

// The coordinator's end of one worker's stream (the gateway's Connect reactor).
class WorkerChannel {
 public:
  virtual ~WorkerChannel() = default;
  // Queues `message` for the worker. Never blocks; a no-op once the stream is closed.
  virtual void Send(v1::CoordinatorMessage message) = 0;
  // Ends the stream with `status`. Idempotent.
  virtual void Close(const absl::Status& status) = 0;
};

// The request's end (the Synthesize reactor).
class RequestObserver {
 public:
  virtual ~RequestObserver() = default;
  // TakeOutput() may have something new. Called from any thread, never blocks; spurious calls
  // are allowed.
  virtual void OnOutputReady() = 0;
};

// A validated request (see SynthesisService for the validation).
struct RequestSpec {
  std::string model;              // name@version
  std::string checkpoint_digest;  // ModelInfo.digest
  int64_t obs_dim = 0;
  int64_t action_dim = 0;
  int64_t max_trajectory_length = 0;  // transitions per trajectory at most: L, or 1 (transition)
  int64_t num_transitions = 0;        // N > 0
  uint64_t seed = 0;
  v1::SynthesisOptions options;                     // every field set (defaults resolved)
  std::optional<v1::InitialStates> initial_states;  // job j takes rows [j·K, (j+1)·K) mod rows
  // A resumed stream starts with job `first_job`, whose output begins at stream index
  // `first_stream_offset` (< num_transitions); both 0 for a new one.
  int64_t first_job = 0;
  int64_t first_stream_offset = 0;

  int64_t states_per_job() const { return options.states_per_job(); }
  // What one job may yield (common/synthesis/job_contract.h).
  JobShape job_shape() const {
    return {options.states_per_job(), options.noises_per_state(), max_trajectory_length};
  }
  // The most transitions one job can yield: K·n·L.
  int64_t max_transitions_per_job() const { return job_shape().max_transitions(); }
};

// What TakeOutput() has for a request.
struct RequestOutput {
  enum class Kind { kNothing, kBatch, kSummary, kError };
  Kind kind = Kind::kNothing;
  int64_t job = -1;              // kBatch: the job index
  int64_t stream_offset = 0;     // kBatch: stream index of the batch's first transition
  TransitionBatch batch;         // kBatch: the job's transitions after the exact-N cut
  v1::SynthesisSummary summary;  // kSummary: the last output of a successful request
  absl::Status status;           // kError: the request failed (nothing follows)
};

// The most bytes a job of `spec` can hold in the coordinator: K·n·L rows of (2·obs_dim +
// action_dim + 1) floats and 2 flag bytes, plus K·n trajectory records. Saturates at INT64_MAX.
int64_t JobBytesBound(const RequestSpec& spec);

struct JobSchedulerOptions {
  int64_t request_buffer_bytes = int64_t{64} << 20;  // per request, see above (>= 1)
  int64_t total_buffer_bytes = int64_t{512} << 20;   // all requests, see above (>= 1)
  int max_attempts = 3;                              // attempts per job before ABORTED (>= 1)
  int64_t max_active_requests = 64;                  // more at once: RESOURCE_EXHAUSTED (>= 1)
  int64_t max_barren_jobs = kMaxBarrenJobs;          // consecutive empty jobs before failing (>= 1)
  absl::Duration no_worker_timeout = absl::Seconds(10);  // see Tick()
  absl::Duration job_lease = absl::Seconds(60);          // see the top; > 0
  std::function<absl::Time()> clock = [] { return absl::Now(); };
  CoordinatorMetrics* metrics = nullptr;  // optional; not owned, must outlive the scheduler
  std::string request_id_prefix;          // default: random hex, so ids differ across restarts
  // Slots a newly registered worker may fill before it has returned a good result; each good
  // (complete, well-formed) result allows one more, up to the slots it claimed. 0: all of them
  // from the start. Keeps a worker that claims 256 slots from winning every job at once.
  int new_worker_slots = 0;
};

class JobScheduler {
 public:
  // INVALID_ARGUMENT naming the field when an option is out of range.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<JobScheduler>> Create(
      JobSchedulerOptions options);

  // Admits a request and returns its id. UNAVAILABLE when no worker is connected (fail fast: the
  // client retries, or waits for health SERVING); RESOURCE_EXHAUSTED when max_active_requests
  // requests are active; the shutdown status after Shutdown(). `observer` is held weakly.
  [[nodiscard]] absl::StatusOr<std::string> AddRequest(RequestSpec spec,
                                                       std::weak_ptr<RequestObserver> observer);
  // The request's next output. Taking an output means the previous one has been fully written to
  // the client (its bytes are released). kBatch outputs come in job order; then one kSummary, or a
  // kError at any point. kNothing: wait for OnOutputReady().
  RequestOutput TakeOutput(const std::string& request_id);
  // Ends a request (client gone, cancelled, finished): cancels its running jobs on the workers
  // and forgets it. Idempotent.
  void CancelRequest(const std::string& request_id);

  // A registered worker with `slots` (>= 1) job slots; `name` is for logs.
  void AddWorker(WorkerSession session, const std::string& name, int slots,
                 std::shared_ptr<WorkerChannel> channel);
  // The worker is gone: its unfinished jobs are re-queued (or their requests fail). Idempotent.
  void RemoveWorker(WorkerSession session, const std::string& reason);
  void OnResult(WorkerSession session, const v1::JobResultChunk& chunk);
  void OnFailure(WorkerSession session, const v1::JobFailure& failure);
  // The worker is draining (v1::Draining): it gets no more jobs, and the jobs it hands back (or
  // still holds when its stream ends) are re-queued without counting as failed attempts.
  void DrainWorker(WorkerSession session);
  // The jobs the worker holds and their progress counts (v1::Heartbeat.jobs).
  void OnHeartbeat(WorkerSession session, const v1::Heartbeat& heartbeat);

  // Whether worker `session` holds a live attempt of a request whose checkpoint digest is
  // `digest` (so it may fetch that checkpoint).
  bool HoldsCheckpoint(WorkerSession session, const std::string& digest) const;

  // Periodic housekeeping (job leases, the no-worker timeout); call every few hundred ms.
  void Tick();
  // Fails every request with `status` and refuses new ones with it.
  void Shutdown(const absl::Status& status);
  // Refuses new requests with `status`; the active ones carry on.
  void StopAdmitting(const absl::Status& status);

  struct Stats {
    int64_t requests = 0;
    int64_t workers = 0;
    int64_t queued_jobs = 0;     // created, waiting for a slot
    int64_t running_jobs = 0;    // assigned to a worker
    int64_t buffered_bytes = 0;  // reserved by all requests (see above)
    int64_t abandoned_jobs = 0;  // expired attempts still holding their workers' slots
  };
  Stats GetStats() const;

 private:
  enum class JobState { kQueued, kRunning, kDone };
  struct Job {
    int64_t index = 0;
    JobState state = JobState::kQueued;
    int attempts_started = 0;            // numbers the attempt ids, so they are never reused
    int failed_attempts = 0;             // counted against max_attempts (hand-backs are not)
    std::string attempt_id;              // of the current (or last) attempt
    WorkerSession worker = 0;            // kRunning: where
    std::optional<WorkerSession> avoid;  // the worker of the last failed attempt
    TransitionBatch result;              // partial while kRunning, complete when kDone
    int64_t sampler_steps = 0;
    int64_t reserved = 0;   // bytes: JobBytesBound until done, then the result's size
    absl::Time progressed;  // kRunning: when the attempt last made progress
    int64_t progress = 0;   // kRunning: its last heartbeat progress count
  };
  enum class RequestState { kActive, kComplete, kFailed };
  struct Request {
    std::string id;
    RequestSpec spec;
    std::weak_ptr<RequestObserver> observer;
    RequestState state = RequestState::kActive;
    absl::Status status;  // kFailed
    absl::Time started;
    int64_t job_bytes_bound = 0;  // JobBytesBound(spec)
    int64_t next_job = 0;         // next job index to create
    int64_t next_delivery = 0;    // next job index to deliver
    bool output_taken = false;    // an output is being written
    std::map<int64_t, Job> jobs;  // created, not yet delivered
    int64_t unfinished_jobs = 0;  // of `jobs`: queued or running
    int64_t queued_jobs = 0;      // of `jobs`: queued (retries waiting for a slot)
    int64_t done_rows = 0;        // of `jobs`: transitions of the done ones
    std::deque<RequestOutput> outbox;
    std::deque<int64_t> outbox_bytes;  // per outbox entry
    int64_t taken_bytes = 0;           // of the output being written
    int64_t reserved_bytes = 0;        // jobs + outbox + taken_bytes
    int64_t delivered = 0;             // transitions
    int64_t barren_run = 0;            // consecutive jobs without a transition
    int64_t jobs_done = 0;   // jobs completed (delivered or waiting), for the yield estimate
    int64_t yield_done = 0;  // their transitions, before the cut at N
    bool summary_taken = false;
    v1::SynthesisSummary summary;
  };
  struct Worker {
    std::string name;
    int slots = 0;
    std::shared_ptr<WorkerChannel> channel;
    std::set<std::string> running;    // attempt ids
    std::set<std::string> abandoned;  // expired attempts it may still be running
    bool draining = false;            // takes no more jobs
    int usable_slots = 0;             // of `slots`: what it has earned (new_worker_slots)
    int free_slots() const {
      if (draining) return 0;
      return usable_slots - static_cast<int>(running.size()) - static_cast<int>(abandoned.size());
    }
  };
  struct AttemptRef {
    uint64_t request_seq = 0;
    int64_t job = 0;
    WorkerSession worker = 0;
  };
  // Calls to make once the mutex is released.
  struct Effects {
    std::vector<std::pair<std::shared_ptr<WorkerChannel>, v1::CoordinatorMessage>> sends;
    std::vector<std::shared_ptr<RequestObserver>> wakes;
    // Workers to disconnect (a malformed result): after the sends.
    std::vector<std::pair<std::shared_ptr<WorkerChannel>, absl::Status>> closes;
    void Run();
  };

  explicit JobScheduler(JobSchedulerOptions options);

  Request* FindRequest(const std::string& id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Advance(Request& r, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Deliver(Request& r, Job& job, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Complete(Request& r, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Fail(Request& r, const absl::Status& status, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void CancelJobs(Request& r, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Re-queues `job`, or fails the request once `max_attempts` attempts failed. `failed` = false:
  // the attempt was handed back (a draining worker) and does not count.
  void Retry(Request& r, Job& job, const absl::Status& why, Effects& fx, bool failed = true)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void AssignJobs(Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The worker for `job`'s next attempt, the one with the most free slots; end() when none fits.
  // A retry never goes back to the worker of its last failed attempt while another worker could
  // run it (not draining, a slot not held by an abandoned attempt): it waits for that worker's
  // slot, so a worker whose job thread hangs cannot take every attempt of one job.
  std::map<WorkerSession, Worker>::iterator PickWorker(const Job& job)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void StartAttempt(Request& r, Job& job, WorkerSession session, Worker& worker, Effects& fx)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Ends the attempt's bookkeeping (slot, id map); the job itself is left to the caller.
  void EndAttempt(const std::string& attempt_id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The live attempt `attempt_id` of `session`, or null (unknown, stale or someone else's).
  Job* LiveAttempt(WorkerSession session, const std::string& attempt_id, Request** request)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Wake(Request& r, Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Whether `r` may create its next job now (N not yet expected, bytes available).
  bool MayCreateJob(const Request& r) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Changes `r`'s reservation by `delta` bytes (and the total).
  void Reserve(Request& r, int64_t delta) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void PublishGauges() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // An abandoned attempt of `session` ended on the worker: its slot is free again.
  void ForgetAbandoned(WorkerSession session, const std::string& attempt_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ExpireLeases(Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A result chunk / failure of the live attempt `job` of `r`.
  void AcceptChunk(WorkerSession session, Request& r, Job& job, const v1::JobResultChunk& chunk,
                   Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FailAttempt(WorkerSession session, Request& r, Job& job, const v1::JobFailure& failure,
                   Effects& fx) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const JobSchedulerOptions options_;
  std::string request_id_prefix_;

  mutable absl::Mutex mu_;
  std::map<uint64_t, Request> requests_ ABSL_GUARDED_BY(mu_);  // by admission order
  std::unordered_map<std::string, uint64_t> request_seq_ ABSL_GUARDED_BY(mu_);
  std::map<WorkerSession, Worker> workers_ ABSL_GUARDED_BY(mu_);
  std::unordered_map<std::string, AttemptRef> attempts_ ABSL_GUARDED_BY(mu_);  // live, by id
  uint64_t next_request_seq_ ABSL_GUARDED_BY(mu_) = 1;
  uint64_t round_robin_after_ ABSL_GUARDED_BY(mu_) = 0;  // last request served a slot
  int64_t reserved_bytes_ ABSL_GUARDED_BY(mu_) = 0;      // all requests' reserved_bytes
  absl::Time no_workers_since_ ABSL_GUARDED_BY(mu_);
  absl::Status shutdown_ ABSL_GUARDED_BY(mu_);
  absl::Status admission_ ABSL_GUARDED_BY(mu_);  // StopAdmitting()
};

}  // namespace rtdiff::server

#endif  // RTDIFF_SERVER_JOB_SCHEDULER_H_
