// Agent benchmark (docs/performance.md): how fast the offline RL agents update on this
// machine, alone and with several seeds training at once.
//
// One RunAgentBenchmark call, in one process and one run:
//   0. untuned (first call in a process only): the single-agent run of step 1 with glibc's
//      default malloc thresholds, before KeepLargeBuffersInHeap() (heap_tuning.h) is applied;
//      heap_tuning_speedup = single / untuned.
//   1. single: one agent (seed 0) runs `warmup` then `updates` updates at `batch` on batches drawn
//      by MixedReplay from a real and a synthetic store of random Maze2D-sized transitions
//      (synthetic share 0.5, so the replay path is timed too): updates per second.
//   2. concurrent: `concurrent` agents (seeds 0..K−1), one thread each, start together and run the
//      same schedule; per-seed and aggregate updates per second (aggregate = total updates / wall
//      time), and aggregate_over_single = aggregate / single from step 1 of this run.
//   3. with algo "sac" (the online learner): TD3+BC at the same sizes, alternated with SAC twice
//      in this run (the best of each), as the reference: sac_over_td3bc = SAC's updates per second
//      / TD3+BC's (TD3+BC updates its actor every second step, SAC every step).
// Compute threads are set to one per agent (ConfigureComputeThreads(1)): with LibTorch's and
// OpenBLAS's pools on 2 cores, one thread per training loop is faster than two (compute_threads.h).
// This is a measurement tool, not a test: nothing here asserts a speed.
//
// Thread-safety: one benchmark at a time per process (it sets the process's compute threads).
#ifndef RTDIFF_CLIENT_BENCH_AGENT_BENCHMARK_H_
#define RTDIFF_CLIENT_BENCH_AGENT_BENCHMARK_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

struct AgentBenchOptions {
  std::string algo = "td3bc";  // td3bc | iql | sac
  int64_t updates = 2000;      // timed updates per agent
  int64_t warmup = 200;        // untimed updates per agent first
  int64_t batch = 256;
  int64_t hidden = 256;
  int64_t obs_dim = 4;  // Maze2D
  int64_t action_dim = 2;
  int concurrent = 2;  // agents training at once in step 2 (>= 1)
};

struct AgentBenchResult {
  AgentBenchOptions options;
  double untuned_single_updates_per_s = 0;  // 0 when the heap was already tuned
  double heap_tuning_speedup = 0;
  double single_updates_per_s = 0;
  std::vector<double> per_seed_updates_per_s;  // step 2, one per agent
  double aggregate_updates_per_s = 0;
  double aggregate_over_single = 0;
  // algo "sac": step 3.
  double reference_td3bc_updates_per_s = 0;
  double alternated_sac_updates_per_s = 0;
  double sac_over_td3bc = 0;
};

// INVALID_ARGUMENT naming the option when one is out of range (or the algo is unknown).
[[nodiscard]] absl::StatusOr<AgentBenchResult> RunAgentBenchmark(const AgentBenchOptions& options);

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_BENCH_AGENT_BENCHMARK_H_
