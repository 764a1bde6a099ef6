#include "common/synthesis/job_contract.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/base/rng.h"
#include "common/base/status_macros.h"

namespace rtdiff {

absl::StatusOr<int64_t> JobInitialStateRow(int64_t job_index, int64_t states_per_job, int64_t i,
                                           int64_t rows) {
  if (job_index < 0 || i < 0 || states_per_job < 1 || rows < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "initial state row: needs job_index >= 0, i >= 0, states_per_job >= 1 and rows >= 1, got ",
        job_index, ", ", i, ", ", states_per_job, ", ", rows));
  }
  // Below 2^63 · 2^63 + 2^63 < 2^127: the 128-bit product and sum cannot wrap.
  using u128 = unsigned __int128;
  const u128 position =
      static_cast<u128>(job_index) * static_cast<u128>(states_per_job) + static_cast<u128>(i);
  return static_cast<int64_t>(position % static_cast<u128>(rows));
}

uint64_t JobSeed(uint64_t request_seed, int64_t job_index) {
  return MixSeed(request_seed, static_cast<uint64_t>(job_index));
}

std::vector<int64_t> PoolStateRows(uint64_t job_seed, int64_t states_per_job, int64_t pool_rows) {
  Rng rng(MixSeed(job_seed, 3));
  std::vector<int64_t> rows(static_cast<size_t>(states_per_job));
  for (int64_t& row : rows) row = static_cast<int64_t>(rng.UniformInt(pool_rows));
  return rows;
}

int64_t RowsKept(int64_t job_rows, int64_t delivered, int64_t num_transitions) {
  return std::max<int64_t>(0, std::min(job_rows, num_transitions - delivered));
}

absl::Status BarrenJobsError(int64_t jobs) {
  return absl::FailedPreconditionError(
      absl::StrCat(jobs,
                   " consecutive jobs produced no transition: every trajectory was cut at its "
                   "first step (is dis_m too small, or the model untrained?)"));
}

absl::Status CheckJobResultBounds(const TransitionBatch& result, const JobShape& shape) {
  if (result.size() > shape.max_transitions()) {
    return absl::InvalidArgumentError(absl::StrCat("result has ", result.size(),
                                                   " transitions, a job yields at most ",
                                                   shape.max_transitions()));
  }
  if (static_cast<int64_t>(result.trajectories.size()) > shape.max_trajectories()) {
    return absl::InvalidArgumentError(absl::StrCat("result has ", result.trajectories.size(),
                                                   " trajectory records, a job has at most ",
                                                   shape.max_trajectories()));
  }
  return absl::OkStatus();
}

absl::Status CheckJobTrajectories(const TransitionBatch& batch, const JobShape& shape,
                                  uint64_t request_seed, int64_t job_index) {
  const uint64_t job_seed = JobSeed(request_seed, job_index);
  int64_t next = 0;
  for (size_t i = 0; i < batch.trajectories.size(); ++i) {
    const TrajectoryRecord& t = batch.trajectories[i];
    if (t.first_transition != next || t.length < 0 || t.length > shape.max_trajectory_length) {
      return absl::InvalidArgumentError(
          absl::StrCat("trajectory ", i, " starts at transition ", t.first_transition,
                       " with length ", t.length, "; expected it to start at ", next,
                       " with a length in [0, ", shape.max_trajectory_length, "]"));
    }
    if (t.job != job_index || t.job_seed != job_seed) {
      return absl::InvalidArgumentError(absl::StrCat("trajectory ", i, " names job ", t.job,
                                                     " seed ", t.job_seed, "; expected job ",
                                                     job_index, " seed ", job_seed));
    }
    if (t.state_index < 0 || t.state_index >= shape.states_per_job || t.noise_index < 0 ||
        t.noise_index >= shape.noises_per_state) {
      return absl::InvalidArgumentError(absl::StrCat(
          "trajectory ", i, " has state_index ", t.state_index, " and noise_index ", t.noise_index,
          "; expected them below ", shape.states_per_job, " and ", shape.noises_per_state));
    }
    if (!std::isfinite(t.cut_distance) || (t.cut_distance != -1.0f && t.cut_distance < 0)) {
      return absl::InvalidArgumentError(absl::StrCat("trajectory ", i, " has cut_distance ",
                                                     t.cut_distance, "; expected -1 or d >= 0"));
    }
    next += t.length;
  }
  if (next != batch.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("trajectories cover ", next, " of ", batch.size(), " transitions"));
  }
  return absl::OkStatus();
}

absl::Status CheckJobResultValues(const TransitionBatch& batch, int64_t from) {
  auto finite = [&](const FloatMatrix& m, const char* field) -> absl::Status {
    for (int64_t i = from * m.cols; i < static_cast<int64_t>(m.data.size()); ++i) {
      if (!std::isfinite(m.data[static_cast<size_t>(i)])) {
        return absl::InvalidArgumentError(
            absl::StrCat(field, " of transition ", i / m.cols, " is not finite"));
      }
    }
    return absl::OkStatus();
  };
  RTDIFF_RETURN_IF_ERROR(finite(batch.observations, "observations"));
  RTDIFF_RETURN_IF_ERROR(finite(batch.actions, "actions"));
  RTDIFF_RETURN_IF_ERROR(finite(batch.next_observations, "next_observations"));
  for (int64_t i = from; i < batch.size(); ++i) {
    const size_t k = static_cast<size_t>(i);
    if (!std::isfinite(batch.rewards[k])) {
      return absl::InvalidArgumentError(absl::StrCat("reward of transition ", i, " is not finite"));
    }
    if (batch.terminals[k] > 1 || batch.timeouts[k] > 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("terminal/timeout flags of transition ", i, " are not 0 or 1"));
    }
  }
  return absl::OkStatus();
}

}  // namespace rtdiff
