#include "common/rpc/job_assignment.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/rpc/wire_format.h"
#include "common/synthesis/job_contract.h"

namespace rtdiff {

namespace {

// Whether `values` floats fill rows × obs_dim exactly, with rows, obs_dim >= 1, compared without
// forming a product that could wrap.
bool FillsRows(int64_t values, int64_t rows, int64_t obs_dim) {
  return rows >= 1 && obs_dim >= 1 && rows <= values / obs_dim && values == rows * obs_dim;
}

absl::Status CheckJobIndex(int64_t job_index, const char* field) {
  if (job_index < 0 || job_index >= kMaxJobIndex) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must be in [0, ", kMaxJobIndex, "), got ", job_index));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::JobAssignment> EncodeJobAssignment(const JobAssignmentSource& job) {
  if (absl::Status s = CheckJobIndex(job.job_index, "job_index"); !s.ok()) return s;
  if (absl::Status s = ValidateJobLimits(FromWireOptions(*job.options)); !s.ok()) return s;
  v1::JobAssignment a;
  a.set_job_id(job.job_id);
  a.set_request_id(job.request_id);
  a.set_job_index(job.job_index);
  a.set_request_seed(job.request_seed);
  a.set_model(job.model);
  a.set_checkpoint_digest(job.checkpoint_digest);
  *a.mutable_options() = *job.options;
  if (job.initial_states != nullptr) {
    const v1::InitialStates& all = *job.initial_states;
    const int64_t k = job.options->states_per_job(), ds = all.obs_dim();
    if (!FillsRows(all.values_size(), all.rows(), ds) ||
        (!all.terminal().empty() && all.terminal_size() != all.rows())) {
      return absl::InvalidArgumentError(
          absl::StrCat("initial_states: ", all.values_size(), " values and ", all.terminal_size(),
                       " terminal flags do not fill rows ", all.rows(), " x obs_dim ", ds));
    }
    v1::InitialStates* mine = a.mutable_initial_states();
    mine->set_rows(k);
    mine->set_obs_dim(ds);
    mine->mutable_values()->Reserve(static_cast<int>(k * ds));  // k <= kMaxWindowsPerJob
    for (int64_t i = 0; i < k; ++i) {
      absl::StatusOr<int64_t> row = JobInitialStateRow(job.job_index, k, i, all.rows());
      if (!row.ok()) return row.status();
      mine->mutable_values()->Add(all.values().begin() + *row * ds,
                                  all.values().begin() + (*row + 1) * ds);
      mine->add_terminal(all.terminal().empty() ? false : all.terminal(static_cast<int>(*row)));
    }
  }
  return a;
}

absl::StatusOr<JobSpec> DecodeJobAssignment(const v1::JobAssignment& a) {
  if (a.job_id().empty()) return absl::InvalidArgumentError("JobAssignment.job_id is empty");
  JobSpec spec;
  spec.job_id = a.job_id();
  spec.request_id = a.request_id();
  spec.job_index = a.job_index();
  spec.request_seed = a.request_seed();
  spec.model = a.model();
  spec.checkpoint_digest = a.checkpoint_digest();
  spec.options = FromWireOptions(a.options());
  if (absl::Status s = ValidateJobLimits(spec.options); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("JobAssignment.options: ", s.message()));
  }
  if (absl::Status s = CheckJobIndex(a.job_index(), "JobAssignment.job_index"); !s.ok()) {
    return s;
  }
  const v1::InitialStates& states = a.initial_states();
  if (states.rows() > 0) {
    if (!FillsRows(states.values_size(), states.rows(), states.obs_dim())) {
      return absl::InvalidArgumentError(absl::StrCat(
          "JobAssignment.initial_states.values has ", states.values_size(), " values, expected ",
          "rows ", states.rows(), " x obs_dim ", states.obs_dim()));
    }
    if (states.terminal_size() != 0 && states.terminal_size() != states.rows()) {
      return absl::InvalidArgumentError(absl::StrCat("JobAssignment.initial_states.terminal has ",
                                                     states.terminal_size(),
                                                     " flags, expected 0 or ", states.rows()));
    }
    spec.initial_states = FloatMatrix(states.rows(), states.obs_dim());
    std::copy(states.values().begin(), states.values().end(), spec.initial_states.data.begin());
    spec.initial_terminal.assign(states.terminal().begin(), states.terminal().end());
  } else if (states.rows() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("JobAssignment.initial_states.rows must be >= 0, got ", states.rows()));
  }
  return spec;
}

}  // namespace rtdiff
