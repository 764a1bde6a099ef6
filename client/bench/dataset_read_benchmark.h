// Dataset read benchmark (docs/performance.md): how long reading a dataset takes in
// each format rtdiff reads, and how much memory the read needs beyond the arrays it returns.
//
// One RunDatasetReadBenchmark call reads every path `repeats` times, interleaved (path 0, 1, …,
// then again), so each format sees the same machine noise; the first read of each path is a
// warm-up (page cache) and is not timed. For each path it reports the median read time, the
// bytes of the arrays read (observations, next_observations, actions, rewards, flags, infos) and
// the read's peak memory: VmHWM − VmRSS before the read, after returning freed heap pages to the
// kernel (malloc_trim) and resetting VmHWM through /proc/self/clear_refs (Linux ≥ 4.0), measured
// on the last read; it includes the returned arrays themselves. Each path's time ratio is
// against its baseline: the nearest D4RL path at or before it in the list (path 0 when none is),
// so `a.hdf5 a-minari b.hdf5 b-minari` compares each Minari read with the same rows as D4RL.
// This is a measurement tool, not a test: nothing here asserts a speed.
//
// Thread-safety: one benchmark at a time per process (it resets the process's VmHWM).
#ifndef RTDIFF_CLIENT_BENCH_DATASET_READ_BENCHMARK_H_
#define RTDIFF_CLIENT_BENCH_DATASET_READ_BENCHMARK_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

struct DatasetReadResult {
  std::string path;
  std::string format;  // d4rl | minari | npz
  int64_t rows = 0;
  int64_t episodes = 0;
  double median_seconds = 0;
  double array_mb = 0;          // the Dataset's arrays
  double peak_mb = 0;           // peak RSS growth during the read (−1 when not measurable)
  std::string baseline;         // the path time_ratio is measured against
  double time_ratio = 1;        // median_seconds / the baseline's
  double peak_over_arrays = 0;  // peak_mb / array_mb
};

// Reads each of `paths` (anything ReadDataset takes) `repeats` + 1 times.
[[nodiscard]] absl::StatusOr<std::vector<DatasetReadResult>> RunDatasetReadBenchmark(
    const std::vector<std::string>& paths, int repeats);

}  // namespace rtdiff

#endif  // RTDIFF_CLIENT_BENCH_DATASET_READ_BENCHMARK_H_
