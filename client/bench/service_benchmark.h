// Service benchmark (docs/performance.md): what distribution costs. One
// RunServiceBenchmark call, in one process tree and one run, measures:
//   1. In-process: the Synthesizer in this process synthesizes `num_transitions` from the
//      checkpoint (its request seed and options), with `threads` × `workers` compute threads.
//   2. End to end: the same request through an rtdiff-coordinator and `workers` rtdiff-worker
//      processes (each with `threads` compute threads, one slot) started on loopback, received
//      by the C++ SynthesisClient in this process.
//      e2e_over_inprocess = in-process seconds / end-to-end seconds (1 = distribution is free);
//      the two alternate `repeats` times and the best (fastest) of each is kept.
//      first_batch_ms is the time from the request to its first transitions at the client. A
//      one-transition request runs first, so the timed one meets workers that already fetched and
//      loaded the checkpoint (the cold request's first batch is cold_first_batch_ms); the
//      in-process run likewise loads its checkpoint before the clock starts.
//      With one worker the two runs use the same threads, so their outputs must be bit-identical
//      (`identical`); with several, in-process sampling uses BLAS threads where the workers run
//      jobs side by side, and outputs differ in rounding (identical is unset).
//   3. Streaming: a trivially fast job (width and embedding 16, no residual block, 1 Heun step, no
//      noise control, 512 states × 8 noises × 32 transitions = 131,072 transitions per job)
//      through a fresh coordinator and `workers` workers with one compute thread each,
//      `stream_transitions` in one request: transitions per second at the client, i.e. the two
//      hops (worker → coordinator → client) and the wire format, not the sampler. The same jobs
//      are also run in this process alone (stream_job_transitions_per_s) to show what the job
//      itself costs, and the CPU seconds each process spent in the run are reported.
// The checkpoint is `model` (a trained one, with its OOD detector when it has one) or, when empty,
// an untrained one of the CPU default size (W 1024, depth 6, Maze2D dims, horizon 32) sampled
// without the detector. Processes are started from `bin_dir` (default: next to this program) and
// stopped (SIGTERM) before returning; scratch files live in a temporary directory removed after.
// This is a measurement tool, not a test: nothing here asserts a speed.
//
// Thread-safety: one benchmark at a time per process (it sets the process's compute threads).
#ifndef RTDIFF_CLIENT_BENCH_SERVICE_BENCHMARK_H_
#define RTDIFF_CLIENT_BENCH_SERVICE_BENCHMARK_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

struct ServiceBenchOptions {
  std::string model;  // checkpoint directory; "" = an untrained default-size one
  int workers = 1;    // rtdiff-worker processes (>= 1)
  int threads = 0;    // compute threads per worker; 0 = cores / workers (at least 1)
  int64_t num_transitions = 50000;
  int64_t sampling_steps = 32;  // Heun steps of the end-to-end request
  uint64_t seed = 1;
  int repeats = 2;  // in-process and service runs, alternated; the best of each
  int64_t stream_transitions = 20000000;
  std::string bin_dir;  // where rtdiff-coordinator and rtdiff-worker are; "" = ours
  // When both are set, the streaming run is also read by the Python client: `python_script`
  // (client/bench/python_stream.py) run with /usr/bin/python3 and PYTHONPATH=`python_dir` (the
  // build's python/ folder), alternated with the C++ client twice, the best of each kept.
  std::string python_dir;
  std::string python_script;
};

struct ServiceBenchResult {
  ServiceBenchOptions options;  // with the defaults resolved
  std::string model;            // what was sampled ("untrained W1024 depth 6" or the directory)
  bool ood_truncation = false;
  double inprocess_seconds = 0;
  double e2e_seconds = 0;
  double e2e_over_inprocess = 0;
  double first_batch_ms = 0;       // warm workers (the checkpoint already in their caches)
  double cold_first_batch_ms = 0;  // the first request: workers fetch and load the checkpoint
  double inprocess_transitions_per_s = 0;
  double e2e_transitions_per_s = 0;
  std::optional<bool> identical;            // set with one worker (same threads on both sides)
  double stream_job_transitions_per_s = 0;  // the stream's jobs run in this process, no transport
  double stream_seconds = 0;
  double stream_transitions_per_s = 0;
  int64_t stream_messages = 0;  // client-side batches received in the streaming run
  // CPU seconds each side used during the streaming run (the client is this process).
  double stream_cpu_seconds_workers = 0;
  double stream_cpu_seconds_coordinator = 0;
  double stream_cpu_seconds_client = 0;
  // With python_dir: the same stream read by the Python client into a numpy replay buffer, and
  // the C++ client's best of two runs beside it.
  double python_stream_transitions_per_s = 0;
  double python_stream_cpu_seconds_client = 0;  // of its best run
  double cpp_best_stream_transitions_per_s = 0;
  double python_over_cpp = 0;  // python / C++ transitions per second
};

// Capacity of one coordinator: for each K in `workers`, a fresh coordinator and K
// rtdiff-worker processes (one slot, one compute thread each) on the tiny streaming checkpoint
// of part 3 (1 Heun step, `states_per_job` × 8 noises × 32 transitions per job, no detector),
// one request of `jobs` jobs received by this process. Jobs are cheap on purpose: what is
// measured is the coordinator's scheduling and streaming, not sampling. With more workers than
// cores the workers share the cores, so jobs/s stops growing at the machine, not at the
// coordinator; coordinator CPU per job is the number that extrapolates.
//
// With `default_model`, the jobs are instead the default model's (untrained W1024 depth 6,
// `sampling_steps` Heun steps, K = `states_per_job`): what "one request over 2 workers against
// one" means for real jobs. Each point also reports how busy every worker's slot was: its
// rtdiff_worker_job_duration_seconds_sum (sampling time) over the request's wall time, read from
// the worker's /metrics before and after.
struct ServiceScaleOptions {
  std::vector<int> workers = {1, 2, 4, 8, 16};  // each >= 1
  int64_t jobs = 400;                           // per point, >= 1
  int64_t states_per_job = 8;                   // >= 1
  bool default_model = false;
  int64_t sampling_steps = 1;  // >= 1
  uint64_t seed = 1;
  std::string bin_dir;  // "" = ours
};

struct ServiceScalePoint {
  int workers = 0;
  int64_t jobs = 0, transitions = 0;
  double seconds = 0;  // request to summary
  double jobs_per_s = 0, transitions_per_s = 0;
  double coordinator_cpu_seconds = 0;  // during the request
  double coordinator_cpu_ms_per_job = 0;
  double coordinator_cpu_ms_per_mb = 0;  // per MiB of transitions streamed to the client
  double coordinator_rss_mb = 0;         // at the end of the request
  double workers_cpu_seconds = 0, client_cpu_seconds = 0;
  // Sampling seconds / wall seconds of the request, per worker: the least busy and the mean.
  double min_worker_busy = 0, mean_worker_busy = 0;
};

// INVALID_ARGUMENT naming the option when one is out of range; FAILED_PRECONDITION when a
// process does not come up; otherwise the first error of a run.
[[nodiscard]] absl::StatusOr<std::vector<ServiceScalePoint>> RunServiceScaleBenchmark(
    const ServiceScaleOptions& options);

// Load: one coordinator (with `coordinator_flags`, e.g. smaller byte budgets)
// and `workers` one-slot, one-thread workers on the tiny streaming checkpoint; for each N in
// `transitions`, in this order and on the same processes, `trainers` concurrent Synthesize calls
// of N transitions each (own channel, own seed), `slow_readers` of them reading at most
// `slow_reader_rate` transitions per second. Every stream is checked exact by the client
// (N rows in order, the summary agreeing); the coordinator's resident set is sampled every 20 ms.
struct ServiceLoadOptions {
  int trainers = 64;                 // >= 1 (the coordinator's --max-requests is 64 by default)
  int slow_readers = 8;              // in [0, trainers]
  double slow_reader_rate = 200000;  // transitions per second, > 0
  int workers = 2;                   // >= 1
  std::vector<int64_t> transitions = {10000, 1000000};  // each >= 1
  int64_t states_per_job = 32;  // K; jobs are K × 8 noises × 32 transitions
  std::vector<std::string> coordinator_flags;
  uint64_t seed = 1;
  std::string bin_dir;  // "" = ours
};

struct ServiceLoadPoint {
  int64_t transitions = 0;  // per request
  int exact_streams = 0;    // of `trainers`
  double seconds = 0;       // first call to last summary
  double slowest_fast_reader_seconds = 0, slowest_slow_reader_seconds = 0;
  double transitions_per_s = 0;  // all streams together
  double coordinator_rss_mb_before = 0, coordinator_rss_mb_peak = 0;
};

// INVALID_ARGUMENT naming the option; FAILED_PRECONDITION when a process does not come up; the
// first stream's error otherwise.
[[nodiscard]] absl::StatusOr<std::vector<ServiceLoadPoint>> RunServiceLoadBenchmark(
    const ServiceLoadOptions& options);

// Runs the three measurements. INVALID_ARGUMENT naming the option when one is out of range;
// FAILED_PRECONDITION when a binary is missing or a process does not come up (its stderr quoted);
// otherwise the first error of a run.
[[nodiscard]] absl::StatusOr<ServiceBenchResult> RunServiceBenchmark(
    const ServiceBenchOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_BENCH_SERVICE_BENCHMARK_H_
