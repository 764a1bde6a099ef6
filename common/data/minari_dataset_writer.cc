// Writing Minari datasets (the reading half is minari_dataset.cc; the contract is
// minari_dataset.h).
#include <H5Cpp.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/base/durable_file.h"
#include "common/base/status_macros.h"
#include "common/data/hdf5_support.h"
#include "common/data/minari_dataset.h"
#include "common/data/minari_layout.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using hdf5::Hdf5Detail;
using hdf5::ScopedSilenceHdf5;
using Json = nlohmann::ordered_json;
using minari::InfoKey;
using minari::kInfoKeys;
using minari::kMainFile;
using minari::kMetadataFile;

// A float as Python's repr writes it in JSON (json.dumps): Infinity / -Infinity for the
// infinities, a shortest round-trip decimal with a ".0" when it would read as an integer.
std::string PythonJsonFloat(double v) {
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  if (std::isnan(v)) return "NaN";
  std::string s = absl::StrFormat("%.17g", v);
  for (int precision = 1; precision < 17; ++precision) {
    const std::string shorter = absl::StrFormat("%.*g", precision, v);
    if (std::strtod(shorter.c_str(), nullptr) == v) {
      s = shorter;
      break;
    }
  }
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

// A float32 Box of shape [dim] serialized as Minari does (serialization.py): its JSON string.
std::string BoxSpaceJson(int64_t dim, double low, double high) {
  std::vector<std::string> lows(static_cast<size_t>(dim), PythonJsonFloat(low));
  std::vector<std::string> highs(static_cast<size_t>(dim), PythonJsonFloat(high));
  return absl::StrCat("{\"type\": \"Box\", \"dtype\": \"float32\", \"shape\": [", dim,
                      "], \"low\": [", absl::StrJoin(lows, ", "), "], \"high\": [",
                      absl::StrJoin(highs, ", "), "]}");
}

// A dataset of `rows` × `cols` (rank 1 when cols == 0) of `file_type`, contiguous. (Minari's
// h5py writes chunked, resizable datasets; its readers do not care, and with one chunk per
// small episode array that layout costs ~2.5 KiB of chunk index per dataset: 3× the file size
// and ~1.5× the read time of a 1M-row maze dataset, bench/dataset_read.sh.)
H5::DataSet CreateArray(H5::Group& g, const std::string& name, const H5::DataType& file_type,
                        int64_t rows, int64_t cols) {
  const int rank = cols == 0 ? 1 : 2;
  const hsize_t dims[2] = {static_cast<hsize_t>(rows), static_cast<hsize_t>(cols)};
  const H5::DataSpace space(rank, dims);
  return g.createDataSet(name, file_type, space);
}

void WriteFloatArray(H5::Group& g, const std::string& name, const float* data, int64_t rows,
                     int64_t cols) {
  H5::DataSet ds = CreateArray(g, name, H5::PredType::IEEE_F32LE, rows, cols);
  if (rows > 0) ds.write(data, H5::PredType::NATIVE_FLOAT);
}

void WriteBoolArray(H5::Group& g, const std::string& name, const uint8_t* data, int64_t rows) {
  const H5::EnumType type = hdf5::H5pyBoolType();
  H5::DataSet ds = CreateArray(g, name, type, rows, 0);
  if (rows > 0) ds.write(data, type);  // validated 0/1: valid int8 enum values
}

template <typename T>
void WriteScalarAttribute(H5::Group& g, const char* name, const H5::PredType& type, T value) {
  H5::Attribute attr = g.createAttribute(name, type, H5::DataSpace(H5S_SCALAR));
  attr.write(type, &value);
}

void WriteEpisodes(const std::string& path, const Dataset& d,
                   const std::vector<EpisodeRange>& episodes, const MinariWriteOptions& o,
                   std::string* current) {
  // Readers open episodes by name (episode_10 lists before episode_2, as in Minari's files).
  H5::H5File file(path, H5F_ACC_TRUNC);
  const int64_t obs_dim = d.obs_dim();
  std::vector<float> obs;
  for (size_t e = 0; e < episodes.size(); ++e) {
    const EpisodeRange& r = episodes[e];
    const int64_t t = r.length();
    *current = absl::StrCat("episode_", e);
    H5::Group g = file.createGroup(*current);
    WriteScalarAttribute<int64_t>(g, "id", H5::PredType::NATIVE_INT64, static_cast<int64_t>(e));
    WriteScalarAttribute<int64_t>(g, "total_steps", H5::PredType::NATIVE_INT64, t);
    if (!o.trajectories.empty()) {
      const TrajectoryRecord& tr = o.trajectories[e];
      WriteScalarAttribute<int64_t>(g, "rtdiff_job", H5::PredType::NATIVE_INT64, tr.job);
      int64_t seed_bits = 0;
      std::memcpy(&seed_bits, &tr.job_seed, sizeof(seed_bits));
      WriteScalarAttribute<int64_t>(g, "rtdiff_seed", H5::PredType::NATIVE_INT64, seed_bits);
      WriteScalarAttribute<int64_t>(g, "rtdiff_state_index", H5::PredType::NATIVE_INT64,
                                    tr.state_index);
      WriteScalarAttribute<int64_t>(g, "rtdiff_noise_index", H5::PredType::NATIVE_INT64,
                                    tr.noise_index);
      WriteScalarAttribute<double>(g, "rtdiff_cut_distance", H5::PredType::NATIVE_DOUBLE,
                                   static_cast<double>(tr.cut_distance));
    }
    obs.resize(static_cast<size_t>((t + 1) * obs_dim));
    std::memcpy(obs.data(), d.observations.row(r.begin), sizeof(float) * t * obs_dim);
    const float* last = d.next_observations.empty() ? d.observations.row(r.end - 1)
                                                    : d.next_observations.row(r.end - 1);
    std::memcpy(obs.data() + t * obs_dim, last, sizeof(float) * obs_dim);
    WriteFloatArray(g, "observations", obs.data(), t + 1, obs_dim);
    WriteFloatArray(g, "actions", d.actions.row(r.begin), t, d.action_dim());
    WriteFloatArray(g, "rewards", d.rewards.data() + r.begin, t, 0);
    WriteBoolArray(g, "terminations", d.terminals.data() + r.begin, t);
    WriteBoolArray(g, "truncations", d.timeouts.data() + r.begin, t);
    H5::Group infos = g.createGroup("infos");
    for (const InfoKey& key : kInfoKeys) {
      if (key.matrix == nullptr) {
        if (!d.action_log_probs.empty()) {
          WriteFloatArray(infos, key.name, d.action_log_probs.data() + r.begin, t, 0);
        }
        continue;
      }
      const FloatMatrix& m = d.*(key.matrix);
      if (!m.empty()) WriteFloatArray(infos, key.name, m.row(r.begin), t, m.cols);
    }
  }
  current->clear();
  file.close();
}

std::string MetadataJson(const Dataset& d, const std::vector<EpisodeRange>& episodes,
                         const MinariWriteOptions& o, double dataset_size_mb) {
  Json j;
  j["total_episodes"] = static_cast<int64_t>(episodes.size());
  j["total_steps"] = d.size();
  j["data_format"] = "hdf5";
  j["observation_space"] = BoxSpaceJson(d.obs_dim(), -std::numeric_limits<double>::infinity(),
                                        std::numeric_limits<double>::infinity());
  j["action_space"] = BoxSpaceJson(d.action_dim(), o.action_low, o.action_high);
  j["dataset_id"] = o.dataset_id;
  j["algorithm_name"] = o.algorithm_name;
  if (!o.description.empty()) j["description"] = o.description;
  j["minari_version"] = kMinariWrittenVersion;
  if (std::isfinite(o.ref_min_score) && std::isfinite(o.ref_max_score)) {
    j["ref_max_score"] = o.ref_max_score;
    j["ref_min_score"] = o.ref_min_score;
  }
  j["dataset_size"] = std::round(dataset_size_mb * 10) / 10;
  j["rtdiff_env_name"] = d.env_name;
  j["rtdiff_level"] = d.level;
  // JSON null for NaN (nlohmann writes NaN as null; a read maps null back to NaN).
  j["rtdiff_behavior_return"] = d.behavior_return;
  j["rtdiff_behavior_normalized_score"] = d.behavior_normalized_score;
  j["rtdiff_final_observation"] = d.next_observations.empty() ? "repeated" : "recorded";
  return j.dump();
}

// The checks a dataset must pass to be written as Minari, beyond ValidateDataset.
// Minari's id syntax, (namespace/)*name-vN, names of letters, digits, '-' and '_' (Minari's
// loader needs the version).
bool IsMinariId(const std::string& id) {
  const std::vector<std::string> parts = absl::StrSplit(id, '/');
  for (const std::string& part : parts) {
    if (part.empty() || part.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVW"
                                               "XYZ0123456789-_") != std::string::npos) {
      return false;
    }
  }
  const std::string& last = parts.back();
  const size_t v = last.rfind("-v");
  return v != std::string::npos && v > 0 && v + 2 < last.size() &&
         last.find_first_not_of("0123456789", v + 2) == std::string::npos;
}

absl::Status CheckWritable(const std::string& dir, const Dataset& d,
                           const std::vector<EpisodeRange>& episodes, const MinariWriteOptions& o) {
  if (!IsMinariId(o.dataset_id)) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": dataset id '", o.dataset_id,
                     "' is not a Minari id ((namespace/)name-vN of letters, digits, '-' and '_', "
                     "e.g. rtdiff/hopper/synthetic-v0)"));
  }
  if (!o.trajectories.empty()) {
    if (o.trajectories.size() != episodes.size()) {
      return absl::InvalidArgumentError(absl::StrCat(dir, ": ", o.trajectories.size(),
                                                     " trajectory records for ", episodes.size(),
                                                     " episodes"));
    }
    for (size_t e = 0; e < episodes.size(); ++e) {
      if (o.trajectories[e].length != episodes[e].length()) {
        return absl::InvalidArgumentError(absl::StrCat(dir, ": trajectory ", e, " has length ",
                                                       o.trajectories[e].length, " but episode ", e,
                                                       " has ", episodes[e].length(), " steps"));
      }
    }
  }
  if (d.next_observations.empty()) return absl::OkStatus();
  const size_t row_bytes = sizeof(float) * static_cast<size_t>(d.obs_dim());
  for (size_t e = 0; e < episodes.size(); ++e) {
    for (int64_t t = episodes[e].begin; t + 1 < episodes[e].end; ++t) {
      if (std::memcmp(d.next_observations.row(t), d.observations.row(t + 1), row_bytes) != 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            dir, ": next_observations row ", t, " differs from observations row ", t + 1,
            " inside episode ", e, " (rows ", episodes[e].begin, "–", episodes[e].end - 1,
            "): Minari stores one observation sequence per episode, so writing it would lose "
            "next_observations"));
      }
    }
  }
  return absl::OkStatus();
}

std::string StripTrailingSlashes(std::string p) {
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return p;
}

// Whether `dir` holds exactly data/metadata.json and data/main_data.hdf5 (what a replace
// deletes).
bool HoldsOnlyAMinariDataset(const std::string& dir) {
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    if (e.path().filename() != "data" || !e.is_directory()) return false;
  }
  int files = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(fs::path(dir) / "data", ec)) {
    const std::string name = e.path().filename().string();
    if ((name != kMetadataFile && name != kMainFile) || !e.is_regular_file()) return false;
    ++files;
  }
  return !ec && files == 2;
}

absl::Status WriteLocked(const std::string& dir_in, const Dataset& d,
                         const MinariWriteOptions& options) {
  const std::string dir = StripTrailingSlashes(dir_in);
  RTDIFF_RETURN_IF_ERROR(ValidateDataset(d, dir));
  const std::vector<EpisodeRange> episodes = SplitEpisodes(d);
  // A trajectory cut to no transitions (the exact-N cut) has no rows and no episode.
  MinariWriteOptions o = options;
  o.trajectories.erase(std::remove_if(o.trajectories.begin(), o.trajectories.end(),
                                      [](const TrajectoryRecord& r) { return r.length == 0; }),
                       o.trajectories.end());
  RTDIFF_RETURN_IF_ERROR(CheckWritable(dir, d, episodes, o));
  std::error_code ec;
  // Missing parents are created, as Minari creates namespace directories.
  if (const fs::path up = fs::path(dir).parent_path(); !up.empty()) fs::create_directories(up, ec);
  std::string parent;
  RTDIFF_RETURN_IF_ERROR(hdf5::CheckWritableDirectory(dir, &parent));
  bool replace = false;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) {
      return absl::InvalidArgumentError(
          absl::StrCat(dir, ": exists and is not a directory; a Minari dataset is a directory"));
    }
    replace = !fs::is_empty(dir, ec);
    if (replace && !HoldsOnlyAMinariDataset(dir)) {
      return absl::InvalidArgumentError(
          absl::StrCat(dir,
                       ": exists and holds more than a Minari dataset (data/metadata.json and "
                       "data/main_data.hdf5); refusing to replace it"));
    }
  }
  const std::string tmp = absl::StrCat(dir, ".tmp.", ::getpid());
  fs::remove_all(tmp, ec);
  absl::Status status;
  std::string current;
  {
    ScopedSilenceHdf5 silence;
    try {
      fs::create_directories(fs::path(tmp) / "data");
      const std::string main_path = (fs::path(tmp) / "data" / kMainFile).string();
      WriteEpisodes(main_path, d, episodes, o, &current);
      status = SyncPath(main_path, false);
      if (status.ok()) {
        const double mb = static_cast<double>(fs::file_size(main_path)) / 1e6;
        status = WriteFileDurably((fs::path(tmp) / "data" / kMetadataFile).string(),
                                  MetadataJson(d, episodes, o, mb));
      }
      if (status.ok()) status = SyncPath((fs::path(tmp) / "data").string(), true);
      if (status.ok()) status = SyncPath(tmp, true);
    } catch (const H5::Exception& e) {
      status = absl::InternalError(absl::StrCat(dir, ": cannot write ",
                                                current.empty() ? "main_data.hdf5" : current,
                                                " in '", tmp, "': ", Hdf5Detail(e)));
    } catch (const std::exception& e) {
      status = absl::InternalError(absl::StrCat(dir, ": cannot write '", tmp, "': ", e.what()));
    }
  }
  if (status.ok()) {
    const std::string old = absl::StrCat(dir, ".old.", ::getpid());
    if (replace) {
      fs::rename(dir, old, ec);
      if (ec) {
        status = absl::InternalError(
            absl::StrCat(dir, ": cannot move the old dataset aside: ", ec.message()));
      }
    }
    if (status.ok()) {
      if (!replace) fs::remove(dir, ec);  // an empty directory, or nothing
      fs::rename(tmp, dir, ec);
      if (ec) {
        status = absl::InternalError(
            absl::StrCat(dir, ": cannot rename '", tmp, "' into place: ", ec.message()));
        if (replace) fs::rename(old, dir, ec);  // put the old one back
      } else if (replace) {
        fs::remove_all(old, ec);
      }
    }
  }
  if (!status.ok()) {
    fs::remove_all(tmp, ec);
    return status;
  }
  SyncPath(parent, true).IgnoreError();
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteMinariDataset(const std::string& dir, const Dataset& dataset,
                                const MinariWriteOptions& options) {
  std::lock_guard<std::mutex> lock(hdf5::Hdf5Mutex());
  return WriteLocked(dir, dataset, options);
}

}  // namespace rtdiff
