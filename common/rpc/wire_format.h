// Conversions between the engine's types (common/) and the wire messages (proto/rtdiff/v1), and
// between absl::Status and grpc::Status. Used by the coordinator, the workers and the client; the
// engine itself never sees a protobuf or gRPC type.
//
// Thread-safety: pure functions.
#ifndef RTDIFF_COMMON_RPC_WIRE_FORMAT_H_
#define RTDIFF_COMMON_RPC_WIRE_FORMAT_H_

#include <grpcpp/support/status.h>

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/data/transition_batch.h"
#include "common/synthesis/synthesis_options.h"
#include "rtdiff/v1/synthesis.pb.h"

namespace rtdiff {

// The only place an absl::Status becomes a grpc::Status (code and message kept).
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

// Splits `batch` (transitions [begin, end)) into wire batches of at most `max_rows` rows each;
// `stream_offset` is added to first_transition fields (the position of row 0 in the stream).
// Trajectories go with the batch holding their first transition.
std::vector<v1::TransitionBatch> ToWireBatches(const TransitionBatch& batch, int64_t stream_offset,
                                               int64_t max_rows);

// Appends a wire batch to `batch`. INVALID_ARGUMENT naming the field when array sizes disagree
// with rows and dims, or rows do not continue `batch` (first_transition != stream_offset +
// batch.size()). Trajectory.first_transition (a stream position on the wire) becomes an index
// into `batch`'s rows.
[[nodiscard]] absl::Status AppendWireBatch(const v1::TransitionBatch& wire, int64_t stream_offset,
                                           TransitionBatch* batch);

// Options with the defaults of SynthesisOptions for unset fields.
SynthesisOptions FromWireOptions(const v1::SynthesisOptions& wire);
v1::SynthesisOptions ToWireOptions(const SynthesisOptions& options);

// Rows that fit comfortably in one message (well under 4 MiB) for these dims.
int64_t MaxRowsPerMessage(int64_t obs_dim, int64_t action_dim);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_RPC_WIRE_FORMAT_H_
