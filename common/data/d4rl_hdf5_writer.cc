// Writing D4RL files (the reading half is d4rl_hdf5.cc; the contract is d4rl_hdf5.h).
#include <H5Cpp.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <mutex>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/data/d4rl_hdf5.h"
#include "common/data/hdf5_support.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using hdf5::CheckWritableDirectory;
using hdf5::FsyncPath;
using hdf5::H5pyBoolType;
using hdf5::Hdf5Detail;
using hdf5::Hdf5Mutex;
using hdf5::ScopedSilenceHdf5;

// Target bytes per chunk: 256 KiB keeps chunks well inside HDF5's default 1 MiB chunk cache
// while giving ~60 chunks for a 1M x 4 float32 array.
constexpr size_t kChunkBytes = 256 * 1024;
constexpr int kGzipLevel = 4;

hsize_t ChunkRows(hsize_t rows, hsize_t row_bytes) {
  const hsize_t target = std::max<hsize_t>(1, kChunkBytes / std::max<hsize_t>(row_bytes, 1));
  return std::max<hsize_t>(1, std::min(rows, target));
}

H5::DSetCreatPropList CompressedChunks(int rank, const hsize_t* dims, size_t elem_size) {
  H5::DSetCreatPropList props;
  hsize_t chunk[2] = {0, rank == 2 ? dims[1] : 1};
  chunk[0] = ChunkRows(dims[0], chunk[1] * elem_size);
  props.setChunk(rank, chunk);
  props.setShuffle();
  props.setDeflate(kGzipLevel);
  return props;
}

// Writes `data` ([rows] when rank == 1, else [rows, cols]) as float32 `name` under `loc`.
void WriteFloats(H5::Group& loc, const std::string& name, const float* data, int64_t rows,
                 int64_t cols, int rank) {
  const hsize_t dims[2] = {static_cast<hsize_t>(rows), static_cast<hsize_t>(cols)};
  const H5::DataSpace space(rank, dims);
  const H5::DSetCreatPropList props = CompressedChunks(rank, dims, sizeof(float));
  H5::DataSet ds = loc.createDataSet(name, H5::PredType::IEEE_F32LE, space, props);
  ds.write(data, H5::PredType::NATIVE_FLOAT);
}

void WriteMatrix(H5::Group& loc, const std::string& name, const FloatMatrix& m) {
  WriteFloats(loc, name, m.data.data(), m.rows, m.cols, 2);
}

void WriteFlags(H5::Group& loc, const std::string& name, const std::vector<uint8_t>& flags) {
  const hsize_t dims[1] = {static_cast<hsize_t>(flags.size())};
  const H5::DataSpace space(1, dims);
  const H5::DSetCreatPropList props = CompressedChunks(1, dims, 1);
  const H5::EnumType type = H5pyBoolType();
  H5::DataSet ds = loc.createDataSet(name, type, space, props);
  // The values are validated 0/1, so the uint8 bytes are already valid int8 enum values.
  ds.write(flags.data(), type);
}

void WriteAuxiliary(H5::H5File& file, const AuxiliaryArray& a) {
  const size_t slash = a.key.find('/');
  H5::Group parent = file.openGroup("/");
  std::string name = a.key;
  if (slash != std::string::npos) {
    const std::string group = a.key.substr(0, slash);
    parent = file.nameExists(group) ? file.openGroup(group) : file.createGroup(group);
    name = a.key.substr(slash + 1);
  }
  const bool is_int = a.type == AuxiliaryArray::Type::kInt64;
  const hsize_t dims[1] = {static_cast<hsize_t>(is_int ? a.ints.size() : a.floats.size())};
  const H5::DataSpace space(1, dims);
  if (dims[0] == 0) {
    parent.createDataSet(name, is_int ? H5::PredType::STD_I64LE : H5::PredType::IEEE_F32LE, space);
    return;
  }
  const H5::DSetCreatPropList props = CompressedChunks(1, dims, is_int ? 8 : 4);
  if (is_int) {
    H5::DataSet ds = parent.createDataSet(name, H5::PredType::STD_I64LE, space, props);
    ds.write(a.ints.data(), H5::PredType::NATIVE_INT64);
  } else {
    H5::DataSet ds = parent.createDataSet(name, H5::PredType::IEEE_F32LE, space, props);
    ds.write(a.floats.data(), H5::PredType::NATIVE_FLOAT);
  }
}

absl::Status ValidateAuxiliary(const std::string& path, const std::vector<AuxiliaryArray>& aux) {
  static const char* kReserved[] = {"observations", "actions",           "rewards", "terminals",
                                    "timeouts",     "next_observations", "infos"};
  std::vector<std::string> seen;
  for (const AuxiliaryArray& a : aux) {
    const size_t slash = a.key.find('/');
    const std::string top = a.key.substr(0, slash);
    bool bad = a.key.empty() || top.empty() ||
               (slash != std::string::npos &&
                (slash + 1 == a.key.size() || a.key.find('/', slash + 1) != std::string::npos));
    for (const char* r : kReserved) bad |= top == r;
    for (const std::string& k : seen)
      bad |= k == a.key || k == top || a.key == k.substr(0, k.find('/'));
    if (bad) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": auxiliary key '", a.key,
                       "' is empty, repeated, nested too deep, or clashes with a D4RL key"));
    }
    seen.push_back(a.key);
  }
  return absl::OkStatus();
}

// Writes the whole file at `tmp` and closes it. Throws H5::Exception on HDF5 errors.
void WriteStringAttribute(H5::Group& root, const char* name, const std::string& text) {
  const H5::StrType type(H5::PredType::C_S1, H5T_VARIABLE);
  H5::Attribute attr = root.createAttribute(name, type, H5::DataSpace(H5S_SCALAR));
  const char* value = text.c_str();
  attr.write(type, &value);
}

void WriteAllKeys(const std::string& tmp, const Dataset& d, const std::vector<AuxiliaryArray>& aux,
                  std::string* key) {
  *key = "";
  H5::H5File file(tmp, H5F_ACC_TRUNC);
  H5::Group root = file.openGroup("/");
  *key = "observations";
  WriteMatrix(root, "observations", d.observations);
  *key = "actions";
  WriteMatrix(root, "actions", d.actions);
  *key = "rewards";
  WriteFloats(root, "rewards", d.rewards.data(), static_cast<int64_t>(d.rewards.size()), 1, 1);
  *key = "terminals";
  WriteFlags(root, "terminals", d.terminals);
  *key = "timeouts";
  WriteFlags(root, "timeouts", d.timeouts);
  if (!d.next_observations.empty()) {
    *key = "next_observations";
    WriteMatrix(root, "next_observations", d.next_observations);
  }
  if (!d.goals.empty() || !d.qpos.empty() || !d.qvel.empty() || !d.action_log_probs.empty()) {
    *key = "infos";
    H5::Group infos = file.createGroup("infos");
    if (!d.goals.empty()) {
      *key = "infos/goal";
      WriteMatrix(infos, "goal", d.goals);
    }
    if (!d.qpos.empty()) {
      *key = "infos/qpos";
      WriteMatrix(infos, "qpos", d.qpos);
    }
    if (!d.qvel.empty()) {
      *key = "infos/qvel";
      WriteMatrix(infos, "qvel", d.qvel);
    }
    if (!d.action_log_probs.empty()) {
      *key = "infos/action_log_probs";
      WriteFloats(infos, "action_log_probs", d.action_log_probs.data(),
                  static_cast<int64_t>(d.action_log_probs.size()), 1, 1);
    }
  }
  if (!d.env_name.empty()) {
    *key = kD4rlEnvNameAttribute;
    WriteStringAttribute(root, kD4rlEnvNameAttribute, d.env_name);
  }
  if (!d.level.empty()) {
    *key = kD4rlLevelAttribute;
    WriteStringAttribute(root, kD4rlLevelAttribute, d.level);
  }
  for (const auto& [name, value] :
       {std::pair{kD4rlBehaviorReturnAttribute, d.behavior_return},
        std::pair{kD4rlBehaviorScoreAttribute, d.behavior_normalized_score}}) {
    if (std::isnan(value)) continue;
    *key = name;
    H5::Attribute attr =
        root.createAttribute(name, H5::PredType::NATIVE_DOUBLE, H5::DataSpace(H5S_SCALAR));
    attr.write(H5::PredType::NATIVE_DOUBLE, &value);
  }
  for (const AuxiliaryArray& a : aux) {
    *key = a.key;
    WriteAuxiliary(file, a);
  }
  *key = "";
  root.close();
  file.close();
}

absl::Status WriteLocked(const std::string& path, const Dataset& dataset,
                         const std::vector<AuxiliaryArray>& aux) {
  RTDIFF_RETURN_IF_ERROR(ValidateDataset(dataset, path));
  RTDIFF_RETURN_IF_ERROR(ValidateAuxiliary(path, aux));
  std::string dir;
  RTDIFF_RETURN_IF_ERROR(CheckWritableDirectory(path, &dir));
  const std::string tmp = absl::StrCat(path, ".tmp.", ::getpid());

  absl::Status status;
  {
    ScopedSilenceHdf5 silence;
    std::string key;
    try {
      WriteAllKeys(tmp, dataset, aux, &key);
    } catch (const H5::Exception& e) {
      const std::string detail = Hdf5Detail(e);
      status = absl::InternalError(
          key.empty() ? absl::StrCat(path, ": cannot write temporary file '", tmp, "': ", detail)
                      : absl::StrCat(path, ": cannot write key '", key, "' to temporary file '",
                                     tmp, "': ", detail));
    } catch (const std::exception& e) {
      status = absl::InternalError(
          absl::StrCat(path, ": cannot write temporary file '", tmp, "': ", e.what()));
    }
  }
  if (status.ok()) status = FsyncPath(tmp, O_RDONLY);
  if (status.ok()) {
    std::error_code ec;
    fs::rename(tmp, path, ec);
    if (ec) {
      status = absl::InternalError(
          absl::StrCat(path, ": cannot rename '", tmp, "' over it: ", ec.message()));
    }
  }
  if (!status.ok()) {
    // Best effort; the file may never have been created. unlink() never removes a directory
    // that happens to sit at `tmp`.
    ::unlink(tmp.c_str());
    return status;
  }
  // Make the rename durable. The file is complete either way, so a failure here is ignored.
  FsyncPath(dir, O_RDONLY | O_DIRECTORY).IgnoreError();
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteD4rlFile(const std::string& path, const Dataset& dataset) {
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  return WriteLocked(path, dataset, {});
}

absl::Status WriteD4rlFile(const std::string& path, const Dataset& dataset,
                           const std::vector<AuxiliaryArray>& auxiliary) {
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  return WriteLocked(path, dataset, auxiliary);
}

}  // namespace rtdiff
