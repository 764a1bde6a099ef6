// The service benchmarks' cluster: an rtdiff-coordinator and its rtdiff-worker processes on
// loopback, started from a bin directory (another build's, to compare two versions), and the
// untrained checkpoint they serve by default.
//
// Thread-safety: a BenchCluster is used from one thread.
#ifndef RTDIFF_CLIENT_BENCH_BENCH_CLUSTER_H_
#define RTDIFF_CLIENT_BENCH_BENCH_CLUSTER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/runtime/child_process.h"

namespace rtdiff {

// An untrained reverse-direction Maze2D-shaped checkpoint (obs 4, action 2, horizon 32) at `dir`.
// time_dim 0 = DefaultTimeDim.
absl::Status WriteUntrainedCheckpoint(const std::string& dir, int64_t width, int64_t depth,
                                      int64_t time_dim, uint64_t seed);

// A coordinator and its workers on loopback, stopped with SIGTERM when destroyed.
class BenchCluster {
 public:
  // Starts rtdiff-coordinator (--listen 127.0.0.1:0 --model-repo `repo`, then `flags`) and
  // `workers` rtdiff-workers (one slot, `threads` threads, metrics on) from `bin_dir`, logging
  // into `work_dir`; returns once every worker has registered. FAILED_PRECONDITION naming the
  // binary or the process that did not come up.
  static absl::StatusOr<std::unique_ptr<BenchCluster>> Start(
      const std::string& bin_dir, const std::string& repo, const std::string& work_dir, int workers,
      int threads, const std::vector<std::string>& flags = {});
  ~BenchCluster();
  BenchCluster(const BenchCluster&) = delete;
  BenchCluster& operator=(const BenchCluster&) = delete;

  const std::string& target() const { return target_; }
  double CoordinatorCpuSeconds() const { return coordinator_->CpuSeconds(); }
  int64_t CoordinatorResidentBytes() const { return coordinator_->ResidentBytes(); }
  double WorkersCpuSeconds() const {
    double total = 0;
    for (const auto& w : workers_) total += w->CpuSeconds();
    return total;
  }
  // Each worker's rtdiff_worker_job_duration_seconds_sum (seconds spent sampling), from its
  // /metrics; -1 for a worker that does not answer.
  std::vector<double> WorkersSamplingSeconds() const;

 private:
  BenchCluster() = default;

  std::unique_ptr<ChildProcess> coordinator_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
  std::vector<int> worker_metrics_ports_;
  std::string target_;
};

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_BENCH_BENCH_CLUSTER_H_
