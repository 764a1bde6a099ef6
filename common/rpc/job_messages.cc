#include "common/rpc/job_messages.h"

#include "absl/strings/str_cat.h"
#include "common/rpc/wire_format.h"

namespace rtdiff {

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

absl::Status AppendJobResultChunk(const v1::JobResultChunk& chunk, const JobShape& shape,
                                  uint64_t request_seed, int64_t job_index,
                                  TransitionBatch* result) {
  const int64_t rows_before = result->size();
  if (chunk.has_batch()) {
    if (absl::Status s = AppendWireBatch(chunk.batch(), 0, result); !s.ok()) return s;
  }
  if (absl::Status s = CheckJobResultBounds(*result, shape); !s.ok()) return s;
  if (absl::Status s = CheckJobResultValues(*result, rows_before); !s.ok()) return s;
  if (!chunk.last()) return absl::OkStatus();
  return CheckJobTrajectories(*result, shape, request_seed, job_index);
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
