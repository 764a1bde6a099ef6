#include "client/bench/dataset_read_benchmark.h"

#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/data/dataset_file.h"

namespace rtdiff {
namespace {

// A "VmRSS:" / "VmHWM:" line of /proc/self/status in MiB, or −1.
double StatusMb(const std::string& key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(key.size())) / 1024.0;
  }
  return -1;
}

// Resets VmHWM to the current RSS; false when the kernel does not allow it.
bool ResetPeak() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.flush();
  return out.good();
}

double ArrayMb(const Dataset& d) {
  const double floats =
      static_cast<double>(d.observations.data.size() + d.next_observations.data.size() +
                          d.actions.data.size() + d.rewards.size() + d.goals.data.size() +
                          d.qpos.data.size() + d.qvel.data.size() + d.action_log_probs.size());
  const double flags = static_cast<double>(d.terminals.size() + d.timeouts.size());
  return (floats * sizeof(float) + flags) / (1 << 20);
}

}  // namespace

absl::StatusOr<std::vector<DatasetReadResult>> RunDatasetReadBenchmark(
    const std::vector<std::string>& paths, int repeats) {
  if (paths.empty()) return absl::InvalidArgumentError("no dataset to read");
  if (repeats < 1) return absl::InvalidArgumentError(absl::StrCat("repeats ", repeats, " < 1"));
  std::vector<DatasetReadResult> results(paths.size());
  std::vector<std::vector<double>> seconds(paths.size());
  for (int round = 0; round <= repeats; ++round) {
    for (size_t i = 0; i < paths.size(); ++i) {
      RTDIFF_ASSIGN_OR_RETURN(const DatasetLocation where, LocateDataset(paths[i]));
      malloc_trim(0);  // the previous read's freed pages leave RSS, so growth is measured
      const bool peak_ok = ResetPeak();
      const double before = StatusMb("VmRSS:");
      const auto start = std::chrono::steady_clock::now();
      absl::StatusOr<Dataset> d = ReadDataset(paths[i]);
      const double s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!d.ok()) return d.status();
      const double peak = StatusMb("VmHWM:");
      if (round > 0) seconds[i].push_back(s);
      DatasetReadResult& r = results[i];
      r.path = paths[i];
      r.format = DatasetFormatName(where.format);
      r.rows = d->size();
      r.episodes = static_cast<int64_t>(SplitEpisodes(*d).size());
      r.array_mb = ArrayMb(*d);
      r.peak_mb = peak_ok && peak >= 0 && before >= 0 ? peak - before : -1;
    }
  }
  for (size_t i = 0; i < paths.size(); ++i) {
    std::vector<double>& s = seconds[i];
    std::sort(s.begin(), s.end());
    results[i].median_seconds = s[s.size() / 2];
  }
  size_t baseline = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    DatasetReadResult& r = results[i];
    if (r.format == DatasetFormatName(DatasetFormat::kD4rl)) baseline = i;
    r.baseline = results[baseline].path;
    r.time_ratio = r.median_seconds / results[baseline].median_seconds;
    r.peak_over_arrays = r.peak_mb >= 0 && r.array_mb > 0 ? r.peak_mb / r.array_mb : -1;
  }
  return results;
}

}  // namespace rtdiff
