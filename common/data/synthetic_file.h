// Synthetic dataset files: what `rtdiff synthesize` writes — the D4RL layout (with
// next_observations; timeouts mark trajectory ends) plus per-trajectory metadata in the
// `trajectories/` group: job, seed (the uint64 job seed's bit pattern as int64), state_index,
// noise_index, length, first_transition (int64) and cut_distance (float32, −1 = not cut).
//
// Thread-safety: as d4rl_hdf5.h (calls are serialised).
#ifndef RTDIFF_COMMON_DATA_SYNTHETIC_FILE_H_
#define RTDIFF_COMMON_DATA_SYNTHETIC_FILE_H_

#include <string>

#include "absl/status/statusor.h"
#include "common/data/transition_batch.h"

namespace rtdiff {

// Writes `batch` atomically to `path`, recording `env_name`.
[[nodiscard]] absl::Status WriteSyntheticFile(const std::string& path, const std::string& env_name,
                                              const TransitionBatch& batch);

// Reads a file written by WriteSyntheticFile. Errors name the file and key (a missing
// `trajectories/` array, lengths that disagree with the transition count, …).
[[nodiscard]] absl::StatusOr<TransitionBatch> ReadSyntheticFile(const std::string& path,
                                                                std::string* env_name = nullptr);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DATA_SYNTHETIC_FILE_H_
