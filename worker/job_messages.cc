#include "worker/job_messages.h"

#include "absl/strings/str_cat.h"
#include "common/rpc/wire_format.h"

namespace rtdiff {

absl::StatusOr<JobSpec> JobSpecFromAssignment(const v1::JobAssignment& a) {
  if (a.job_id().empty()) return absl::InvalidArgumentError("JobAssignment.job_id is empty");
  JobSpec spec;
  spec.job_id = a.job_id();
  spec.request_id = a.request_id();
  spec.job_index = a.job_index();
  spec.request_seed = a.request_seed();
  spec.model = a.model();
  spec.checkpoint_digest = a.checkpoint_digest();
  spec.options = FromWireOptions(a.options());
  if (a.job_index() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("JobAssignment.job_index must be >= 0, got ", a.job_index()));
  }
  const v1::InitialStates& states = a.initial_states();
  if (states.rows() > 0) {
    if (states.obs_dim() <= 0 ||
        static_cast<int64_t>(states.values_size()) != states.rows() * states.obs_dim()) {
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

std::vector<v1::WorkerMessage> JobOutcomeMessages(const std::string& job_id,
                                                  const JobOutcome& outcome) {
  std::vector<v1::WorkerMessage> messages;
  if (!outcome.batch.ok()) {
    v1::JobFailure* failure = messages.emplace_back().mutable_failure();
    failure->set_job_id(job_id);
    failure->set_code(static_cast<int>(outcome.batch.status().code()));
    failure->set_message(std::string(outcome.batch.status().message()));
    failure->set_retryable(IsRetryable(outcome.batch.status().code()));
    return messages;
  }
  const TransitionBatch& batch = *outcome.batch;
  std::vector<v1::TransitionBatch> wire =
      ToWireBatches(batch, 0, MaxRowsPerMessage(batch.observations.cols, batch.actions.cols));
  messages.reserve(wire.size());
  for (size_t i = 0; i < wire.size(); ++i) {
    v1::JobResultChunk* chunk = messages.emplace_back().mutable_result();
    chunk->set_job_id(job_id);
    *chunk->mutable_batch() = std::move(wire[i]);
    if (i + 1 == wire.size()) {
      chunk->set_last(true);
      chunk->set_sampler_steps(outcome.sampler_steps);
      chunk->set_seconds(outcome.seconds);
    }
  }
  return messages;
}

bool IsRetryable(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kDeadlineExceeded:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kAborted:
    case absl::StatusCode::kInternal:
    case absl::StatusCode::kDataLoss:
    case absl::StatusCode::kUnknown:
      return true;
    default:
      return false;
  }
}

}  // namespace rtdiff
