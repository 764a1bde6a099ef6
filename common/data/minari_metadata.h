// Minari's metadata as rtdiff reads it (common/data/minari_dataset.h): the serialized
// gymnasium spaces of observations and actions, how a space's leaves map to a Dataset's
// columns, and metadata.json (or Minari 0.4's root attributes). Internal to rtdiff::hdf5.
#ifndef RTDIFF_COMMON_DATA_MINARI_METADATA_H_
#define RTDIFF_COMMON_DATA_MINARI_METADATA_H_

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff::minari {

// A serialized gymnasium space, as much of it as the arrays' layout needs.
struct Space {
  enum class Kind { kBox, kDiscrete, kDict, kTuple };
  Kind kind = Kind::kBox;
  std::vector<int64_t> shape;                           // Box
  std::vector<std::pair<std::string, Space>> children;  // Dict (key order kept) / Tuple (_index_k)
  int64_t Columns() const {
    if (kind == Kind::kDiscrete) return 1;
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    return n;
  }
};

// One HDF5 dataset of an episode that fills columns [column, column + columns) of a Dataset
// matrix: `path` is relative to the episode group, e.g. "observations/observation".
struct Leaf {
  std::string path;
  int64_t column = 0;
  int64_t columns = 0;
  std::vector<int64_t> shape;  // the space's per-step shape (empty for Discrete)
};

// Appends the leaves of `s` (Box and Discrete spaces, depth first, Dict keys in their order) at
// `path`, from column *column on.
void FlattenLeaves(const Space& s, const std::string& path, std::vector<Leaf>* leaves,
                   int64_t* column);

// PointMaze's Dict {achieved_goal [2], desired_goal [2], observation [4]}.
bool IsPointMazeSpace(const Space& s);

// What rtdiff takes from a dataset's metadata; the rtdiff_* fields are the attributes rtdiff's
// own writer adds (env name, level, behaviour return and score).
struct Metadata {
  std::string dataset_id;
  std::string minari_version;
  int64_t total_episodes = 0;
  int64_t total_steps = 0;
  Space observation_space;
  Space action_space;
  std::string env_spec;
  double ref_min_score = std::numeric_limits<double>::quiet_NaN();
  double ref_max_score = std::numeric_limits<double>::quiet_NaN();
  bool has_rtdiff_env_name = false;
  std::string rtdiff_env_name;
  std::string rtdiff_level;
  double rtdiff_behavior_return = std::numeric_limits<double>::quiet_NaN();
  double rtdiff_behavior_score = std::numeric_limits<double>::quiet_NaN();
  bool final_observation_repeated = false;
};

// The metadata of the dataset whose data directory is `data_dir`: its metadata.json, or for
// Minari 0.4 the root attributes of main_data.hdf5. An error names the file and the field that
// is missing or not what rtdiff reads (e.g. a version outside kMinariSupportedVersions).
absl::StatusOr<Metadata> ReadMetadata(const std::string& data_dir);

}  // namespace rtdiff::minari

#endif  // RTDIFF_COMMON_DATA_MINARI_METADATA_H_
