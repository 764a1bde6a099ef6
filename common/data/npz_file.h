// SynthER's .npz layout for synthetic transitions: a zip archive (what numpy's savez and
// savez_compressed write) of five .npy arrays in raw environment units,
//
//   observations       [N, obs_dim]     float32
//   actions            [N, action_dim]  float32
//   rewards            [N]              float32
//   next_observations  [N, obs_dim]     float32
//   terminals          [N]              float32, 0.0 or 1.0
//
// plus, when rtdiff writes it, `timeouts` [N] float32 (0/1: where a synthetic trajectory ends;
// SynthER ignores keys it does not know). `rtdiff synthesize --out F.npz` writes it and `rtdiff
// agent train --synthetic F.npz` reads it; the Python client's `save_npz` writes the same keys.
//
// Reading accepts what numpy writes: stored or deflated entries (zlib), zip64 records, .npy
// format 1.0–3.0, C order, little-endian float32/float64, any integer or bool type (converted
// to float32; flags must be 0 or 1). Trajectory metadata (`trajectories/` in the HDF5 synthetic
// file) has no place in this layout and is not written.
//
// Thread-safety: reentrant functions.
#ifndef RTDIFF_COMMON_DATA_NPZ_FILE_H_
#define RTDIFF_COMMON_DATA_NPZ_FILE_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/data/dataset.h"

namespace rtdiff {

// What ReadNpzDataset may allocate by default for the arrays it decodes (as ReadD4rlFile's).
inline constexpr int64_t kDefaultNpzReadBudgetBytes = int64_t{8} << 30;

// Whether `path` names an .npz file (its extension, case-insensitive).
bool IsNpzPath(const std::string& path);

// Writes observations, actions, rewards, next_observations, terminals and timeouts of `dataset`
// (which must pass ValidateDataset and have next_observations) to `path` as float32 .npy entries
// of an uncompressed zip (np.savez's format), atomically (a temporary file renamed over `path`).
// INVALID_ARGUMENT for a dataset that does not qualify or an array past 4 GiB (no zip64 on
// write); the I/O error naming the path otherwise.
[[nodiscard]] absl::Status WriteNpzDataset(const std::string& path, const Dataset& dataset);

// Reads an .npz in the layout above into a Dataset (timeouts all 0 when the file has none). On
// failure the one-line message starts with `source`/`path` and names the entry and what was
// expected, e.g. "aug.npz: entry 'rewards.npy' has shape (10, 2), expected (N,) or (N, 1)".
// Codes: NOT_FOUND for a missing file; INVALID_ARGUMENT for a file that is not a zip, a missing
// key, a bad .npy header, dtype, shape, CRC, a non-finite value or a flag other than 0/1;
// RESOURCE_EXHAUSTED when the entries would decode to more than `max_bytes`.
[[nodiscard]] absl::StatusOr<Dataset> ReadNpzDataset(
    const std::string& path, int64_t max_bytes = kDefaultNpzReadBudgetBytes);
// The same on the file's bytes (`source` names them in messages); never crashes on any input.
[[nodiscard]] absl::StatusOr<Dataset> ParseNpzDataset(
    const std::string& bytes, const std::string& source,
    int64_t max_bytes = kDefaultNpzReadBudgetBytes);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DATA_NPZ_FILE_H_
