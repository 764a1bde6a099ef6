// Job results on the wire, both directions (proto/rtdiff/v1/worker.proto): the worker encodes a
// JobOutcome as WorkerGateway messages, the coordinator decodes and checks them against the job
// contract (common/synthesis/job_contract.h). Assignments, the other message of a job, are in
// common/rpc/job_assignment.h.
//
// A successful job becomes one or more JobResultChunk messages: the batch split by
// ToWireBatches(batch, 0, MaxRowsPerMessage(obs_dim, action_dim)) (first_transition counts within
// the job), `last` set on the final chunk together with sampler_steps and seconds. A failed or
// cancelled job becomes one JobFailure{code, message, retryable}.
//
// Thread-safety: pure functions.
#ifndef RTDIFF_COMMON_RPC_JOB_MESSAGES_H_
#define RTDIFF_COMMON_RPC_JOB_MESSAGES_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/data/transition_batch.h"
#include "common/synthesis/job_contract.h"
#include "rtdiff/v1/worker.pb.h"

namespace rtdiff {

// The messages reporting `outcome` of job `job_id` (see the top of this file).
std::vector<v1::WorkerMessage> JobOutcomeMessages(const std::string& job_id,
                                                  const JobOutcome& outcome);

// A failure with this code may succeed when the coordinator runs the job again (on this or
// another worker): UNAVAILABLE, DEADLINE_EXCEEDED, RESOURCE_EXHAUSTED, ABORTED, INTERNAL,
// DATA_LOSS, UNKNOWN. Not retryable: the request itself is wrong or cannot be served
// (INVALID_ARGUMENT, FAILED_PRECONDITION — e.g. a corrupt checkpoint —, NOT_FOUND, OUT_OF_RANGE,
// UNIMPLEMENTED, PERMISSION_DENIED, UNAUTHENTICATED, ALREADY_EXISTS) or it was cancelled
// (CANCELLED answers the coordinator's CancelJob).
bool IsRetryable(absl::StatusCode code);

// The coordinator's side: appends `chunk` (a part of job `job_index` of a request with
// `request_seed`) to `result`, then checks what arrived against the contract — at most K·n·L
// transitions and K·n records so far, finite values and 0/1 flags in the new rows, and, on the
// last chunk, trajectory records that are this job's. INVALID_ARGUMENT naming what is wrong;
// `result` may then hold part of the chunk (the caller discards it).
[[nodiscard]] absl::Status AppendJobResultChunk(const v1::JobResultChunk& chunk,
                                                const JobShape& shape, uint64_t request_seed,
                                                int64_t job_index, TransitionBatch* result);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_RPC_JOB_MESSAGES_H_
