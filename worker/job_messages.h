// The worker's side of job results: a JobOutcome as WorkerGateway messages
// (proto/rtdiff/v1/worker.proto). Assignments are decoded by common/rpc/job_assignment.h.
//
// A successful job becomes one or more JobResultChunk messages: the batch split by
// ToWireBatches(batch, 0, MaxRowsPerMessage(obs_dim, action_dim)) (first_transition counts within
// the job), `last` set on the final chunk together with sampler_steps and seconds. A failed or
// cancelled job becomes one JobFailure{code, message, retryable}.
//
// Thread-safety: pure functions.
#ifndef RTDIFF_WORKER_JOB_MESSAGES_H_
#define RTDIFF_WORKER_JOB_MESSAGES_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "rtdiff/v1/worker.pb.h"
#include "worker/job_runner.h"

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

}  // namespace rtdiff

#endif  // RTDIFF_WORKER_JOB_MESSAGES_H_
