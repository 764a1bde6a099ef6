#include "common/data/minari_dataset.h"

#include <H5Cpp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <new>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "common/base/status_macros.h"
#include "common/data/hdf5_support.h"
#include "common/data/minari_layout.h"
#include "common/data/minari_metadata.h"

namespace rtdiff {
namespace {

using minari::FlattenLeaves;
using minari::IsPointMazeSpace;
using minari::kInfoKeys;
using minari::kMainFile;
using minari::kMetadataFile;
using minari::Leaf;
using minari::Metadata;
using minari::ReadMetadata;
using minari::Space;

namespace fs = std::filesystem;
using hdf5::Hdf5Detail;
using hdf5::ScopedSilenceHdf5;
using hdf5::ShapeString;
using hdf5::TypeClassName;
using Json = nlohmann::ordered_json;

// Arrays larger than this many elements are refused before allocating (as d4rl_hdf5.cc).
constexpr uint64_t kMaxElements = uint64_t{1} << 32;

// ---------------------------------------------------------------------------------------------
// Reading the episodes.

// The data directory of a dataset directory (DIR/data) or DIR itself when it is one.
std::string DataDirectory(const std::string& dir) {
  std::error_code ec;
  const fs::path data = fs::path(dir) / "data";
  if (fs::is_directory(data, ec)) return data.string();
  return dir;
}

// A scalar attribute of `group` of HDF5 class `type_class`, read as `native`; nullopt when it is
// absent or is not one value of that class.
template <typename T>
std::optional<T> ScalarAttribute(const H5::Group& group, const char* name, H5T_class_t type_class,
                                 const H5::PredType& native) {
  if (!group.attrExists(name)) return std::nullopt;
  H5::Attribute attr = group.openAttribute(name);
  if (attr.getTypeClass() != type_class || attr.getSpace().getSimpleExtentNpoints() != 1) {
    return std::nullopt;
  }
  T value{};
  attr.read(native, &value);
  return value;
}

// The trajectory record WriteMinariDataset stores in a synthetic episode's rtdiff_* attributes
// (length and first_transition are the caller's); nullopt unless all of them are there.
std::optional<TrajectoryRecord> ReadTrajectoryRecord(const H5::Group& episode) {
  const H5::PredType& i64 = H5::PredType::NATIVE_INT64;
  const auto job = ScalarAttribute<int64_t>(episode, "rtdiff_job", H5T_INTEGER, i64);
  const auto seed = ScalarAttribute<int64_t>(episode, "rtdiff_seed", H5T_INTEGER, i64);
  const auto state = ScalarAttribute<int64_t>(episode, "rtdiff_state_index", H5T_INTEGER, i64);
  const auto noise = ScalarAttribute<int64_t>(episode, "rtdiff_noise_index", H5T_INTEGER, i64);
  const auto cut = ScalarAttribute<double>(episode, "rtdiff_cut_distance", H5T_FLOAT,
                                           H5::PredType::NATIVE_DOUBLE);
  if (!job || !seed || !state || !noise || !cut) return std::nullopt;
  TrajectoryRecord r;
  r.job = *job;
  std::memcpy(&r.job_seed, &*seed, sizeof(r.job_seed));
  r.state_index = *state;
  r.noise_index = *noise;
  r.cut_distance = static_cast<float>(*cut);
  return r;
}

// Reads episode datasets into the Dataset, checking every shape against the episode's T.
class EpisodeReader {
 public:
  EpisodeReader(const std::string& main_path, std::string* current)
      : path_(main_path), current_(*current) {}

  // Shape of `name` (relative to the group), its type checked to be numeric. `rows_expected`
  // and `columns` are what the layout needs; `why` explains rows_expected in messages.
  absl::StatusOr<H5::DataSet> Open(const H5::Group& episode, const std::string& episode_name,
                                   const std::string& name, int64_t rows_expected, int64_t columns,
                                   const std::string& why, bool flags) {
    const std::string key = absl::StrCat(episode_name, "/", name);
    current_ = key;
    if (!LinkExists(episode, name)) {
      return absl::InvalidArgumentError(absl::StrCat(path_, ": ", key, " is missing"));
    }
    if (episode.childObjType(name) != H5O_TYPE_DATASET) {
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": ", key, " is a group, expected a dataset"));
    }
    H5::DataSet ds = episode.openDataSet(name);
    const H5T_class_t cls = ds.getTypeClass();
    const bool numeric = cls == H5T_FLOAT || cls == H5T_INTEGER || (flags && cls == H5T_ENUM);
    if (!numeric) {
      return absl::InvalidArgumentError(absl::StrCat(
          path_, ": ", key, " has type ", TypeClassName(cls), ", expected ",
          flags ? "bool (HDF5 enum {FALSE=0, TRUE=1}), integer or float" : "float or integer"));
    }
    const H5::DataSpace space = ds.getSpace();
    const int rank = space.getSimpleExtentType() == H5S_NULL ? -1 : space.getSimpleExtentNdims();
    std::vector<hsize_t> dims(static_cast<size_t>(std::max(rank, 0)), 0);
    if (rank > 0) space.getSimpleExtentDims(dims.data());
    if (rank < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": ", key, " has rank ", rank, ", expected one row per step"));
    }
    uint64_t per_row = 1;
    for (size_t k = 1; k < dims.size(); ++k) {
      if (dims[k] != 0 && per_row > kMaxElements / dims[k]) per_row = kMaxElements + 1;
      per_row *= dims[k];
    }
    if (static_cast<int64_t>(dims[0]) != rows_expected) {
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": ", key, " has ", dims[0], " rows (shape ", ShapeString(dims),
                       "), expected ", rows_expected, " (", why, ")"));
    }
    if (static_cast<int64_t>(per_row) != columns) {
      return absl::InvalidArgumentError(absl::StrCat(path_, ": ", key, " has shape ",
                                                     ShapeString(dims), ", expected ", columns,
                                                     " value(s) per step (from the space)"));
    }
    return ds;
  }

  // Reads `ds` (rows × columns) as float32 into `out` and checks every value is finite.
  absl::Status ReadFloats(const H5::DataSet& ds, int64_t rows, int64_t columns, float* out) {
    if (rows * columns == 0) return absl::OkStatus();
    ds.read(out, H5::PredType::NATIVE_FLOAT);
    for (int64_t i = 0; i < rows * columns; ++i) {
      if (!std::isfinite(out[i])) {
        return absl::InvalidArgumentError(
            absl::StrCat(path_, ": ", current_, " holds a non-finite value (", out[i], ") at row ",
                         i / columns, ", expected finite values"));
      }
    }
    return absl::OkStatus();
  }

  // Reads a [rows] flag dataset (bool enum, integer or float) whose values must be 0 or 1.
  absl::Status ReadFlags(const H5::DataSet& ds, int64_t rows, uint8_t* out) {
    std::vector<int64_t> values(static_cast<size_t>(rows), 0);
    const H5T_class_t cls = ds.getTypeClass();
    if (rows > 0) {
      if (cls == H5T_ENUM) {
        RTDIFF_RETURN_IF_ERROR(
            hdf5::ReadEnumValues(ds, absl::StrCat(path_, ": ", current_), &values));
      } else if (cls == H5T_INTEGER) {
        ds.read(values.data(), H5::PredType::NATIVE_INT64);
      } else {
        std::vector<double> d(values.size());
        ds.read(d.data(), H5::PredType::NATIVE_DOUBLE);
        for (size_t i = 0; i < d.size(); ++i) values[i] = d[i] == 1.0 ? 1 : (d[i] == 0.0 ? 0 : 2);
      }
    }
    for (int64_t i = 0; i < rows; ++i) {
      if (values[i] != 0 && values[i] != 1) {
        return absl::InvalidArgumentError(
            absl::StrCat(path_, ": ", current_, " holds a value other than 0 or 1 at row ", i));
      }
      out[i] = static_cast<uint8_t>(values[i]);
    }
    return absl::OkStatus();
  }

  static bool LinkExists(const H5::Group& g, const std::string& name) {
    // nameExists("a/b") fails when "a" is missing: check each level.
    std::string prefix;
    for (absl::string_view part : absl::StrSplit(name, '/')) {
      prefix = prefix.empty() ? std::string(part) : absl::StrCat(prefix, "/", part);
      if (!g.nameExists(prefix)) return false;
    }
    return true;
  }

 private:
  const std::string& path_;
  std::string& current_;
};

// Which infos keys episode_0 has, with their per-step widths (0 = absent).
struct InfoWidths {
  int64_t width[4] = {0, 0, 0, 0};
};

InfoWidths ProbeInfos(H5::H5File& file, bool skip_goal) {
  InfoWidths w;
  if (!file.nameExists("episode_0") || !file.nameExists("episode_0/infos")) return w;
  if (file.childObjType("episode_0/infos") != H5O_TYPE_GROUP) return w;
  H5::Group infos = file.openGroup("episode_0/infos");
  for (int k = 0; k < 4; ++k) {
    if (skip_goal && k == 0) continue;
    const char* name = kInfoKeys[k].name;
    if (!infos.nameExists(name) || infos.childObjType(name) != H5O_TYPE_DATASET) continue;
    const H5::DataSpace space = infos.openDataSet(name).getSpace();
    const int rank = space.getSimpleExtentNdims();
    if (rank < 1 || rank > 2) continue;
    hsize_t dims[2] = {0, 1};
    space.getSimpleExtentDims(dims);
    if (kInfoKeys[k].matrix == nullptr && rank == 2 && dims[1] != 1) continue;
    w.width[k] = rank == 2 ? static_cast<int64_t>(dims[1]) : 1;
    if (kInfoKeys[k].matrix != nullptr && rank == 1) w.width[k] = 0;  // a matrix key needs 2-D
  }
  return w;
}

absl::StatusOr<Dataset> ReadLocked(const std::string& dir, MinariInfo* info, int64_t max_bytes) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    return absl::NotFoundError(absl::StrCat(dir, ": no such Minari dataset directory"));
  }
  if (!fs::is_directory(dir, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": not a directory, expected a Minari dataset directory"));
  }
  const std::string data_dir = DataDirectory(dir);
  RTDIFF_ASSIGN_OR_RETURN(const Metadata m, ReadMetadata(data_dir));
  const std::string main_path = (fs::path(data_dir) / kMainFile).string();
  const std::string meta_path = (fs::path(data_dir) / kMetadataFile).string();
  if (!fs::is_regular_file(main_path, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat(main_path, ": missing, expected the episodes (Minari's HDF5 data file)"));
  }

  // The layout: observation leaves, goal leaf (PointMaze), action leaf.
  const bool pointmaze = IsPointMazeSpace(m.observation_space);
  std::vector<Leaf> obs_leaves;
  std::optional<Leaf> goal_leaf;
  int64_t obs_dim = 0;
  if (pointmaze) {
    obs_leaves.push_back(Leaf{"observations/observation", 0, 4, {4}});
    goal_leaf = Leaf{"observations/desired_goal", 0, 2, {2}};
    obs_dim = 4;
  } else if (m.observation_space.kind == Space::Kind::kBox ||
             m.observation_space.kind == Space::Kind::kDiscrete) {
    obs_leaves.push_back(Leaf{"observations", 0, m.observation_space.Columns(), {}});
    obs_dim = m.observation_space.Columns();
  } else {
    FlattenLeaves(m.observation_space, "observations", &obs_leaves, &obs_dim);
  }
  const int64_t action_dim = m.action_space.Columns();
  const int64_t n = m.total_steps;

  ScopedSilenceHdf5 silence;
  std::string current;
  bool opened = false;
  try {
    if (!H5::H5File::isHdf5(main_path)) {
      return absl::InvalidArgumentError(
          absl::StrCat(main_path, ": not an HDF5 file (no HDF5 signature found)"));
    }
    H5::H5File file(main_path, H5F_ACC_RDONLY);
    opened = true;
    InfoWidths infos = ProbeInfos(file, pointmaze);
    int64_t goal_cols = pointmaze ? 2 : infos.width[0];
    int64_t row_floats = 2 * obs_dim + action_dim + 1 + goal_cols;
    for (int k = 1; k < 4; ++k) row_floats += infos.width[k];
    // Float arrays plus two flag bytes per row, then the largest episode's int64 flag buffer.
    const uint64_t bytes = static_cast<uint64_t>(n) * (static_cast<uint64_t>(row_floats) * 4 + 2);
    if (n > 0 &&
        (static_cast<uint64_t>(n) > kMaxElements || bytes > static_cast<uint64_t>(max_bytes))) {
      return absl::ResourceExhaustedError(absl::StrFormat(
          "%s: key 'total_steps' is %d: %.1f MiB of arrays, past the read budget of %.1f MiB",
          meta_path, n, static_cast<double>(bytes) / (1 << 20),
          static_cast<double>(max_bytes) / (1 << 20)));
    }
    Dataset d;
    // One spare row: an episode's T+1 observations are read in place, and its last row is
    // overwritten by the next episode's first.
    d.observations = FloatMatrix(n + 1, obs_dim);
    d.next_observations = FloatMatrix(n, obs_dim);
    d.actions = FloatMatrix(n, action_dim);
    d.rewards.assign(static_cast<size_t>(n), 0.0f);
    d.terminals.assign(static_cast<size_t>(n), 0);
    d.timeouts.assign(static_cast<size_t>(n), 0);
    if (goal_cols > 0) d.goals = FloatMatrix(n, goal_cols);
    for (int k = 1; k < 3; ++k) {
      if (infos.width[k] > 0) d.*(kInfoKeys[k].matrix) = FloatMatrix(n, infos.width[k]);
    }
    if (infos.width[3] > 0) d.action_log_probs.assign(static_cast<size_t>(n), 0.0f);

    EpisodeReader reader(main_path, &current);
    std::vector<float> scratch;
    std::vector<TrajectoryRecord> records;
    bool every_episode_recorded = true;
    int64_t offset = 0;
    for (int64_t e = 0; e < m.total_episodes; ++e) {
      const std::string name = absl::StrCat("episode_", e);
      current = name;
      if (!file.nameExists(name) || file.childObjType(name) != H5O_TYPE_GROUP) {
        return absl::InvalidArgumentError(absl::StrCat(main_path, ": ", name, " is missing (",
                                                       meta_path, " says total_episodes is ",
                                                       m.total_episodes, ")"));
      }
      H5::Group episode = file.openGroup(name);
      // T: the total_steps attribute, or the length of rewards when a file lacks it.
      int64_t t =
          ScalarAttribute<int64_t>(episode, "total_steps", H5T_INTEGER, H5::PredType::NATIVE_INT64)
              .value_or(-1);
      if (t < 0 && EpisodeReader::LinkExists(episode, "rewards") &&
          episode.childObjType("rewards") == H5O_TYPE_DATASET) {
        const H5::DataSpace space = episode.openDataSet("rewards").getSpace();
        if (space.getSimpleExtentNdims() >= 1) {
          hsize_t dims[4] = {0, 0, 0, 0};
          if (space.getSimpleExtentNdims() <= 4) space.getSimpleExtentDims(dims);
          t = static_cast<int64_t>(dims[0]);
        }
      }
      if (t < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            main_path, ": ", name, " has neither a total_steps attribute nor rewards"));
      }
      if (offset + t > n) {
        return absl::InvalidArgumentError(absl::StrCat(main_path, ": the episodes up to ", name,
                                                       " hold ", offset + t, " steps, more than ",
                                                       meta_path, "'s total_steps ", n));
      }
      const std::string steps_why = absl::StrCat("total_steps ", t);
      const std::string obs_why =
          absl::StrCat("total_steps ", t, " + 1: Minari stores the final observation");
      // Observations: T+1 rows, in place for a single leaf, else scattered into columns.
      for (const Leaf& leaf : obs_leaves) {
        RTDIFF_ASSIGN_OR_RETURN(H5::DataSet ds, reader.Open(episode, name, leaf.path, t + 1,
                                                            leaf.columns, obs_why, false));
        if (obs_leaves.size() == 1) {
          RTDIFF_RETURN_IF_ERROR(
              reader.ReadFloats(ds, t + 1, leaf.columns, d.observations.row(offset)));
        } else {
          scratch.resize(static_cast<size_t>((t + 1) * leaf.columns));
          RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(ds, t + 1, leaf.columns, scratch.data()));
          for (int64_t r = 0; r <= t; ++r) {
            std::memcpy(d.observations.row(offset + r) + leaf.column,
                        scratch.data() + r * leaf.columns, sizeof(float) * leaf.columns);
          }
        }
      }
      if (t > 0) {
        std::memcpy(d.next_observations.row(offset), d.observations.row(offset + 1),
                    sizeof(float) * t * obs_dim);
      }
      if (goal_leaf.has_value()) {
        RTDIFF_ASSIGN_OR_RETURN(
            H5::DataSet ds, reader.Open(episode, name, goal_leaf->path, t + 1, 2, obs_why, false));
        scratch.resize(static_cast<size_t>((t + 1) * 2));
        RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(ds, t + 1, 2, scratch.data()));
        if (t > 0) std::memcpy(d.goals.row(offset), scratch.data(), sizeof(float) * t * 2);
      }
      {
        RTDIFF_ASSIGN_OR_RETURN(
            H5::DataSet ds, reader.Open(episode, name, "actions", t, action_dim, steps_why, false));
        RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(ds, t, action_dim, d.actions.row(offset)));
      }
      {
        RTDIFF_ASSIGN_OR_RETURN(H5::DataSet ds,
                                reader.Open(episode, name, "rewards", t, 1, steps_why, false));
        RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(ds, t, 1, d.rewards.data() + offset));
      }
      for (const auto& [key, flags] :
           {std::pair{"terminations", &d.terminals}, std::pair{"truncations", &d.timeouts}}) {
        RTDIFF_ASSIGN_OR_RETURN(H5::DataSet ds,
                                reader.Open(episode, name, key, t, 1, steps_why, true));
        RTDIFF_RETURN_IF_ERROR(reader.ReadFlags(ds, t, flags->data() + offset));
      }
      // infos: T rows (hand-built) or T+1 (the collector's, reset info first): the first T.
      for (int k = 0; k < 4; ++k) {
        if (infos.width[k] == 0 || (k == 0 && pointmaze)) continue;
        const std::string rel = absl::StrCat("infos/", kInfoKeys[k].name);
        const std::string key = absl::StrCat(name, "/", rel);
        current = key;
        if (!EpisodeReader::LinkExists(episode, rel)) {
          // Not in every episode: the Dataset goes without it.
          infos.width[k] = 0;
          if (kInfoKeys[k].matrix == nullptr) {
            d.action_log_probs = std::vector<float>();
          } else {
            d.*(kInfoKeys[k].matrix) = FloatMatrix();
          }
          continue;
        }
        int64_t rows = t;
        {
          const H5::DataSpace space = episode.openDataSet(rel).getSpace();
          hsize_t dims[2] = {0, 0};
          if (space.getSimpleExtentNdims() >= 1 && space.getSimpleExtentNdims() <= 2) {
            space.getSimpleExtentDims(dims);
            if (static_cast<int64_t>(dims[0]) == t + 1) rows = t + 1;
          }
        }
        RTDIFF_ASSIGN_OR_RETURN(H5::DataSet ds,
                                reader.Open(episode, name, rel, rows, infos.width[k],
                                            absl::StrCat("total_steps ", t, " or ", t + 1), false));
        scratch.resize(static_cast<size_t>(rows * infos.width[k]));
        RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(ds, rows, infos.width[k], scratch.data()));
        float* dst = kInfoKeys[k].matrix == nullptr ? d.action_log_probs.data() + offset
                                                    : (d.*(kInfoKeys[k].matrix)).row(offset);
        if (t > 0) std::memcpy(dst, scratch.data(), sizeof(float) * t * infos.width[k]);
      }
      if (every_episode_recorded) {
        std::optional<TrajectoryRecord> record = ReadTrajectoryRecord(episode);
        every_episode_recorded = record.has_value();
        if (record.has_value()) {
          record->length = t;
          record->first_transition = offset;
          records.push_back(*record);
        }
      }
      // An episode that is not the last and ends unmarked: a timeout says where it ends.
      if (t > 0 && e + 1 < m.total_episodes && d.terminals[offset + t - 1] == 0 &&
          d.timeouts[offset + t - 1] == 0) {
        d.timeouts[offset + t - 1] = 1;
      }
      offset += t;
    }
    current.clear();
    if (const std::string extra = absl::StrCat("episode_", m.total_episodes);
        file.nameExists(extra)) {
      return absl::InvalidArgumentError(absl::StrCat(main_path, ": holds ", extra, ", but ",
                                                     meta_path, " says total_episodes is ",
                                                     m.total_episodes));
    }
    file.close();
    if (offset != n) {
      return absl::InvalidArgumentError(absl::StrCat(meta_path, ": key 'total_steps' is ", n,
                                                     ", but the ", m.total_episodes,
                                                     " episodes hold ", offset, " steps"));
    }
    d.observations.rows = n;
    d.observations.data.resize(static_cast<size_t>(n * obs_dim));
    if (m.final_observation_repeated) d.next_observations = FloatMatrix();
    d.env_name = m.has_rtdiff_env_name ? m.rtdiff_env_name : m.dataset_id;
    d.level = m.rtdiff_level;
    d.behavior_return = m.rtdiff_behavior_return;
    d.behavior_normalized_score = m.rtdiff_behavior_score;
    RTDIFF_RETURN_IF_ERROR(ValidateDataset(d, main_path));
    if (info != nullptr) {
      info->dataset_id = m.dataset_id;
      info->minari_version = m.minari_version;
      info->env_spec = m.env_spec;
      info->ref_min_score = m.ref_min_score;
      info->ref_max_score = m.ref_max_score;
      info->total_episodes = m.total_episodes;
      info->observation_layout =
          pointmaze ? "pointmaze"
                    : (obs_leaves.size() == 1 && obs_leaves[0].path == "observations"
                           ? "box"
                           : "flattened dict/tuple");
      info->final_observation_repeated = m.final_observation_repeated;
      if (every_episode_recorded) info->trajectories = std::move(records);
    }
    return d;
  } catch (const H5::Exception& e) {
    const std::string detail = Hdf5Detail(e);
    if (!opened) {
      return absl::InvalidArgumentError(absl::StrCat(
          main_path, ": cannot open as an HDF5 file (truncated or corrupt?): ", detail));
    }
    return absl::InvalidArgumentError(absl::StrCat(main_path, ": cannot read ",
                                                   current.empty() ? "file" : current,
                                                   " (file truncated or corrupt?): ", detail));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat(main_path, ": out of memory reading ", current.empty() ? "file" : current));
  }
}

}  // namespace

bool IsMinariDatasetDirectory(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return false;
  if (fs::is_directory(fs::path(dir) / "data", ec)) return true;
  return fs::exists(fs::path(dir) / kMetadataFile, ec) || fs::exists(fs::path(dir) / kMainFile, ec);
}

std::string MinariDatasetsRoot() {
  const char* root = std::getenv("MINARI_DATASETS_PATH");
  if (root != nullptr && root[0] != '\0') return root;
  const char* home = std::getenv("HOME");
  if (home == nullptr || home[0] == '\0') return "";
  return (fs::path(home) / ".minari" / "datasets").string();
}

absl::StatusOr<std::string> FindMinariDataset(const std::string& dataset_id) {
  const char* env = std::getenv("MINARI_DATASETS_PATH");
  const bool from_env = env != nullptr && env[0] != '\0';
  const std::string root = MinariDatasetsRoot();
  const std::string where =
      from_env ? absl::StrCat("MINARI_DATASETS_PATH=", root)
               : absl::StrCat("the default root ", root.empty() ? "~/.minari/datasets" : root,
                              " (set MINARI_DATASETS_PATH to look elsewhere)");
  if (root.empty()) {
    return absl::NotFoundError(
        absl::StrCat("'", dataset_id,
                     "' is not a file or directory, and there is no Minari root to look it "
                     "up in as a dataset id (neither MINARI_DATASETS_PATH nor HOME is set)"));
  }
  const std::string path = (fs::path(root) / dataset_id).string();
  if (!dataset_id.empty() && dataset_id.front() != '/' && !absl::StrContains(dataset_id, "..") &&
      IsMinariDatasetDirectory(path)) {
    return path;
  }
  return absl::NotFoundError(absl::StrCat("'", dataset_id,
                                          "' is not a file or directory, and not a Minari "
                                          "dataset id either: looked for ",
                                          path, "/data under ", where));
}

absl::StatusOr<Dataset> ReadMinariDataset(const std::string& dir, MinariInfo* info,
                                          int64_t max_bytes) {
  if (max_bytes <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": read budget ", max_bytes, " bytes, expected > 0"));
  }
  std::lock_guard<std::mutex> lock(hdf5::Hdf5Mutex());
  return ReadLocked(dir, info, max_bytes);
}

}  // namespace rtdiff
