// The job contract: what job j of a synthesis request is, wherever it runs. One process
// (Synthesizer::Synthesize) and the service (the coordinator's JobScheduler handing jobs to
// workers) split a request the same way, so a request's stream is bit for bit the local file:
//
//   - job j's seed is JobSeed(S, j) = MixSeed(S, j); its K initial states are drawn from the
//     checkpoint's pool with PoolStateRows(seed, K, rows), or are rows JobInitialStateRow(j, K, i,
//     rows) of explicit initial states;
//   - a job yields at most K·n trajectories of at most L transitions (JobShape), in order;
//   - jobs are delivered in index order, and of the last one only what reaches exactly N is kept
//     (RowsKept);
//   - kMaxBarrenJobs consecutive jobs that yield nothing fail the request (BarrenJobsError);
//   - what a worker returns is checked against all of it before it reaches a client
//     (CheckJobResultBounds, CheckJobResultValues, CheckJobTrajectories).
//
// Torch-free: the coordinator links it. Thread-safety: pure functions.
#ifndef RTDIFF_COMMON_SYNTHESIS_JOB_CONTRACT_H_
#define RTDIFF_COMMON_SYNTHESIS_JOB_CONTRACT_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/data/transition_batch.h"

namespace rtdiff {

// Every job index of a request is in [0, kMaxJobIndex): a request of at most 2^36 transitions
// with at most a hundred consecutive empty jobs needs fewer than 2^43, so the bound only refuses
// indices that arrive from the wire (a resume point) or that no request could reach.
inline constexpr int64_t kMaxJobIndex = int64_t{1} << 48;

// With explicit initial states (`rows` of them), job j's i-th state is row (j·K + i) mod rows,
// K = states_per_job: the coordinator slices a job's states with it, the worker takes them.
// Exact (no overflow) for every 0 ≤ j < 2^63, 0 ≤ i, K ≥ 1, rows ≥ 1; INVALID_ARGUMENT naming the
// argument for a negative j or i, or K or rows below 1 (never a row outside [0, rows)).
[[nodiscard]] absl::StatusOr<int64_t> JobInitialStateRow(int64_t job_index, int64_t states_per_job,
                                                         int64_t i, int64_t rows);

// Job j's seed: MixSeed(request_seed, j). Everything random in the job derives from it.
uint64_t JobSeed(uint64_t request_seed, int64_t job_index);

// The pool rows of a job's K initial states when the request names none: K draws, uniform over
// [0, pool_rows), from Rng(MixSeed(job_seed, 3)). pool_rows must be >= 1.
std::vector<int64_t> PoolStateRows(uint64_t job_seed, int64_t states_per_job, int64_t pool_rows);

// What one job of a request may produce.
struct JobShape {
  int64_t states_per_job = 0;         // K
  int64_t noises_per_state = 0;       // n
  int64_t max_trajectory_length = 0;  // L (1 for transition models)
  int64_t max_trajectories() const { return states_per_job * noises_per_state; }
  int64_t max_transitions() const { return max_trajectories() * max_trajectory_length; }
};

// Of a job's `job_rows`, the rows kept when `delivered` of `num_transitions` are already out: all
// of them, or the first (num_transitions - delivered) of the job that reaches N.
int64_t RowsKept(int64_t job_rows, int64_t delivered, int64_t num_transitions);

// What running one job gave: its transitions (or why there are none), the Heun steps it ran and
// its sampling time. The worker reports it (common/rpc/job_messages.h).
struct JobOutcome {
  absl::StatusOr<TransitionBatch> batch;  // CANCELLED when the job was cancelled
  int64_t sampler_steps = 0;              // Heun steps the job ran (0 unless it succeeded)
  double seconds = 0;  // sampling wall time (excludes queueing and checkpoint loading)
};

// Consecutive jobs without a transition after which a request fails.
inline constexpr int64_t kMaxBarrenJobs = 100;
// FAILED_PRECONDITION: `jobs` consecutive jobs produced no transition (the one message).
absl::Status BarrenJobsError(int64_t jobs);

// A (partial) result of a job holds at most K·n·L transitions and K·n trajectory records.
[[nodiscard]] absl::Status CheckJobResultBounds(const TransitionBatch& result,
                                                const JobShape& shape);
// Rows [from_row, size) hold finite values and 0/1 flags.
[[nodiscard]] absl::Status CheckJobResultValues(const TransitionBatch& result, int64_t from_row);
// A complete result's trajectory records tile its rows in order, and each is one job
// `job_index` of `request_seed` can produce: its index and seed, a state index below K, a noise
// index below n, a length within L, a cut distance that is -1 or a finite d >= 0.
[[nodiscard]] absl::Status CheckJobTrajectories(const TransitionBatch& result,
                                                const JobShape& shape, uint64_t request_seed,
                                                int64_t job_index);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_SYNTHESIS_JOB_CONTRACT_H_
