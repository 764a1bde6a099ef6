// D4RL HDF5 files: reading and writing a Dataset in the D4RL on-disk layout (docs/algorithm.md §1).
//
// Layout (one HDF5 dataset per key, row t = time step t, N rows):
//
//   observations       [N, obs_dim]     required
//   actions            [N, action_dim]  required
//   rewards            [N] or [N, 1]    required
//   terminals          [N]              required
//   timeouts           [N]              optional on read (all 0 when absent); always written
//   next_observations  [N, obs_dim]     optional
//   infos/goal         [N, g]           optional
//   infos/qpos         [N, nq]          optional
//   infos/qvel         [N, nv]          optional
//
// A string attribute `env_name` on the root group, when present, fills Dataset::env_name (and is
// written when Dataset::env_name is non-empty). Any other keys in a file are ignored.
//
// Thread-safety: both functions may be called from any thread; calls are serialized by an internal
// mutex (the HDF5 C++ API is not safe to use concurrently). Do not have the same path open for
// writing elsewhere while calling them.
#ifndef RTDIFF_COMMON_DATA_D4RL_HDF5_H_
#define RTDIFF_COMMON_DATA_D4RL_HDF5_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/data/dataset.h"

namespace rtdiff {

// The root attributes rtdiff writes and reads besides the arrays (D4RL's files carry none of
// them; h5py reads them as file.attrs[...]).
inline constexpr char kD4rlEnvNameAttribute[] = "env_name";                         // string
inline constexpr char kD4rlLevelAttribute[] = "level";                              // string
inline constexpr char kD4rlBehaviorReturnAttribute[] = "behavior_return";           // double
inline constexpr char kD4rlBehaviorScoreAttribute[] = "behavior_normalized_score";  // double

// What a read may allocate by default: 8 GiB, ~8x the largest D4RL locomotion/maze file.
inline constexpr int64_t kDefaultHdf5ReadBudgetBytes = int64_t{8} << 30;

// Reads the D4RL file at `path`, allocating at most `max_bytes` for its arrays and their
// conversion buffers (4 bytes per float element, 9–17 per flag). The shapes are checked against
// the budget before each array is allocated, so a small file that declares a huge compressed
// array (a "gzip bomb") is refused without reading it.
//
// Float arrays may be stored with any HDF5 float or integer type (e.g. float64); they are
// converted to float32 by HDF5. terminals/timeouts may be h5py bools (an HDF5 enum
// {FALSE=0, TRUE=1}), any integer type, or any float type; every value must be 0 or 1.
//
// On success the result has passed ValidateDataset(result, path). On failure nothing is returned
// (there is no partial load) and the status carries a one-line message that starts with `path`,
// names the offending key and says what was expected, e.g.
//   "/d/maze.hdf5: key 'observations' has rank 1, expected 2"
// Codes: NotFound if `path` does not exist; InvalidArgument if it cannot be opened, is not an
// HDF5 file, is truncated or corrupt, lacks a required key, or holds a key of the wrong kind
// (group vs. dataset), type, rank or length, a non-finite float, a flag other than 0/1, or no
// rows, or `max_bytes` ≤ 0; ResourceExhausted naming the key if the arrays pass `max_bytes` (or
// more than 2^32 elements in one array) or do not fit in memory; Internal for unexpected errors.
//
// libhdf5 itself is not hardened against hostile files (it has a history of CVEs on crafted
// files): read only files you trust; the budget bounds memory, not libhdf5's parser.
[[nodiscard]] absl::StatusOr<Dataset> ReadD4rlFile(const std::string& path,
                                                   int64_t max_bytes = kDefaultHdf5ReadBudgetBytes);

// Writes `dataset` to `path` in the D4RL layout, replacing any existing file.
//
// The dataset is checked with ValidateDataset(dataset, path) first; nothing is written if it
// fails. Every non-empty array is written as float32 (rewards as [N]); terminals and timeouts are
// written as h5py-compatible bools (HDF5 enum {FALSE=0, TRUE=1} over int8, read by h5py as
// dtype bool); the infos group is created only when goals/qpos/qvel/action_log_probs is
// non-empty; env_name and level become string attributes of the root, behavior_return and
// behavior_normalized_score float64 ones (each only when set). Arrays are
// chunked (about 256 KiB per chunk) and compressed with shuffle + gzip level 4.
//
// The write is atomic: data goes to `path + ".tmp.<pid>"` in the same directory, which is fsynced
// and renamed over `path` only after it has been completely written. On failure the temporary
// file is removed, `path` is left as it was, and the one-line message starts with `path`.
// Codes: InvalidArgument if the dataset fails ValidateDataset (or the parent is not a directory);
// NotFound if the directory does not exist; PermissionDenied if it is not writable; Internal if
// HDF5, fsync or rename fails.
[[nodiscard]] absl::Status WriteD4rlFile(const std::string& path, const Dataset& dataset);

// A 1-D array stored beside the D4RL keys, e.g. per-trajectory metadata "trajectories/length".
// Exactly one of the value vectors is used, chosen by `type`. The key is "name" or "group/name";
// it must not be one of the D4RL keys above.
struct AuxiliaryArray {
  enum class Type { kFloat32, kInt64 };
  std::string key;
  Type type = Type::kFloat32;
  std::vector<float> floats;
  std::vector<int64_t> ints;
};

// WriteD4rlFile, plus `auxiliary` arrays written in the same atomic write. INVALID_ARGUMENT naming
// the key when a key is empty, nested deeper than one group, repeated or a D4RL key.
[[nodiscard]] absl::Status WriteD4rlFile(const std::string& path, const Dataset& dataset,
                                         const std::vector<AuxiliaryArray>& auxiliary);

// Reads one 1-D auxiliary array (float32 or int64 storage, returned as `type` says). NOT_FOUND
// naming the file and key when it is absent; INVALID_ARGUMENT when it is not 1-D numeric;
// RESOURCE_EXHAUSTED when it would take more than `max_bytes`.
[[nodiscard]] absl::StatusOr<AuxiliaryArray> ReadAuxiliaryArray(
    const std::string& path, const std::string& key, AuxiliaryArray::Type type,
    int64_t max_bytes = kDefaultHdf5ReadBudgetBytes);

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DATA_D4RL_HDF5_H_
