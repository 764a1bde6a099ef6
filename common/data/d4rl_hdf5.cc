#include "common/data/d4rl_hdf5.h"

#include <H5Cpp.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <mutex>
#include <new>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/base/status_macros.h"
#include "common/data/hdf5_support.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using hdf5::Hdf5Detail;
using hdf5::Hdf5Mutex;
using hdf5::ScopedSilenceHdf5;
using hdf5::ShapeString;
using hdf5::TypeClassName;

// Arrays larger than this many elements are refused before allocating (16 GiB of float32).
constexpr uint64_t kMaxElements = uint64_t{1} << 32;

// What a key must look like.
enum class Shape {
  kMatrix,  // [N, d]
  kVector,  // [N] or [N, 1]
};

struct KeySpec {
  const char* key;
  Shape shape;
  const char* expected;  // human-readable expected shape, e.g. "[N, obs_dim]"
};

class FileReader {
 public:
  // `current_key` receives the key being worked on, for messages about HDF5 exceptions; the
  // arrays read (and their conversion buffers) may take at most `budget_bytes` in total.
  FileReader(const std::string& path, H5::H5File& file, std::string* current_key,
             int64_t budget_bytes)
      : path_(path),
        file_(file),
        current_key_(*current_key),
        budget_left_(budget_bytes),
        budget_(budget_bytes) {}

  // Opens `spec.key`. Returns nullopt if the key is absent and not required.
  absl::StatusOr<std::optional<H5::DataSet>> Open(const KeySpec& spec, bool required) {
    current_key_ = spec.key;
    const std::string key = spec.key;
    const size_t slash = key.find('/');
    if (slash != std::string::npos) {
      // Check the parent group first: nameExists("a/b") fails when "a" is missing.
      const std::string parent = key.substr(0, slash);
      if (!file_.nameExists(parent)) return MissingOrAbsent(spec, required);
      if (file_.childObjType(parent) != H5O_TYPE_GROUP) {
        return absl::InvalidArgumentError(absl::StrCat(
            path_, ": key '", parent, "' is not a group, expected a group holding '", key, "'"));
      }
    }
    if (!file_.nameExists(key)) return MissingOrAbsent(spec, required);
    const H5O_type_t type = file_.childObjType(key);
    if (type != H5O_TYPE_DATASET) {
      return absl::InvalidArgumentError(absl::StrCat(
          path_, ": key '", key, "' is a ", type == H5O_TYPE_GROUP ? "group" : "named datatype",
          ", expected a dataset of shape ", spec.expected));
    }
    return std::optional<H5::DataSet>(file_.openDataSet(key));
  }

  // Reads a float array (any float or integer storage type) converted to float32.
  absl::Status ReadFloats(const KeySpec& spec, const H5::DataSet& ds, FloatMatrix* out) {
    current_key_ = spec.key;
    const H5T_class_t cls = ds.getTypeClass();
    if (cls != H5T_FLOAT && cls != H5T_INTEGER) {
      return absl::InvalidArgumentError(absl::StrCat(path_, ": key '", spec.key, "' has type ",
                                                     TypeClassName(cls),
                                                     ", expected a float or integer type"));
    }
    int64_t rows = 0;
    int64_t cols = 0;
    RTDIFF_RETURN_IF_ERROR(CheckShape(spec, ds, sizeof(float), &rows, &cols));
    *out = FloatMatrix(rows, cols);
    if (!out->data.empty()) ds.read(out->data.data(), H5::PredType::NATIVE_FLOAT);
    return absl::OkStatus();
  }

  // Reads a [N] float array.
  absl::Status ReadFloatVector(const KeySpec& spec, const H5::DataSet& ds,
                               std::vector<float>* out) {
    FloatMatrix m;
    RTDIFF_RETURN_IF_ERROR(ReadFloats(spec, ds, &m));
    *out = std::move(m.data);
    return absl::OkStatus();
  }

  // Reads a [N] flag array stored as an h5py bool (enum), an integer or a float type; every
  // value must be 0 or 1.
  absl::Status ReadFlags(const KeySpec& spec, const H5::DataSet& ds, std::vector<uint8_t>* out) {
    current_key_ = spec.key;
    int64_t rows = 0;
    int64_t cols = 0;
    const H5T_class_t cls = ds.getTypeClass();
    // int64 values, a float64 buffer for float storage, and the uint8 flags kept.
    const int64_t bytes_per_row = 8 + (cls == H5T_FLOAT ? 8 : 0) + 1;
    RTDIFF_RETURN_IF_ERROR(CheckShape(spec, ds, bytes_per_row, &rows, &cols));
    const size_t n = static_cast<size_t>(rows);
    std::vector<int64_t> values(n, 0);
    if (cls == H5T_INTEGER) {
      if (n > 0) ds.read(values.data(), H5::PredType::NATIVE_INT64);
    } else if (cls == H5T_FLOAT) {
      std::vector<double> d(n, 0.0);
      if (n > 0) ds.read(d.data(), H5::PredType::NATIVE_DOUBLE);
      for (size_t i = 0; i < n; ++i) {
        if (d[i] != 0.0 && d[i] != 1.0) {
          return absl::InvalidArgumentError(absl::StrCat(path_, ": key '", spec.key, "' holds ",
                                                         d[i], " at row ", i, ", expected 0 or 1"));
        }
        values[i] = d[i] == 1.0 ? 1 : 0;
      }
    } else if (cls == H5T_ENUM) {
      RTDIFF_RETURN_IF_ERROR(
          hdf5::ReadEnumValues(ds, absl::StrCat(path_, ": key '", spec.key, "'"), &values));
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": key '", spec.key, "' has type ", TypeClassName(cls),
                       ", expected bool (HDF5 enum {FALSE=0, TRUE=1}), integer or float"));
    }
    out->assign(n, 0);
    for (size_t i = 0; i < n; ++i) {
      if (values[i] != 0 && values[i] != 1) {
        return absl::InvalidArgumentError(absl::StrCat(
            path_, ": key '", spec.key, "' holds ", values[i], " at row ", i, ", expected 0 or 1"));
      }
      (*out)[i] = static_cast<uint8_t>(values[i]);
    }
    return absl::OkStatus();
  }

 private:
  // nullopt for an absent optional key, an error for an absent required one.
  absl::StatusOr<std::optional<H5::DataSet>> MissingOrAbsent(const KeySpec& spec,
                                                             bool required) const {
    if (!required) return std::optional<H5::DataSet>();
    return absl::InvalidArgumentError(absl::StrCat(path_, ": required key '", spec.key,
                                                   "' is missing, expected a dataset of shape ",
                                                   spec.expected));
  }

  // Checks rank/shape against `spec`, the element count against kMaxElements, and charges
  // elements × `bytes_per_element` to the read budget.
  absl::Status CheckShape(const KeySpec& spec, const H5::DataSet& ds, int64_t bytes_per_element,
                          int64_t* rows, int64_t* cols) {
    const H5::DataSpace space = ds.getSpace();
    if (space.getSimpleExtentType() == H5S_NULL) {
      return absl::InvalidArgumentError(absl::StrCat(path_, ": key '", spec.key,
                                                     "' has an empty (null) dataspace, expected ",
                                                     "shape ", spec.expected));
    }
    const int rank = space.getSimpleExtentNdims();
    std::vector<hsize_t> dims(static_cast<size_t>(std::max(rank, 0)), 0);
    if (rank > 0) space.getSimpleExtentDims(dims.data());
    const std::string got = ShapeString(dims);
    if (spec.shape == Shape::kMatrix) {
      if (rank != 2) {
        return absl::InvalidArgumentError(absl::StrCat(path_, ": key '", spec.key, "' has rank ",
                                                       rank, ", expected 2 (shape ", spec.expected,
                                                       ", got ", got, ")"));
      }
    } else if (rank != 1 && !(rank == 2 && dims[1] == 1)) {
      return absl::InvalidArgumentError(absl::StrCat(path_, ": key '", spec.key, "' has rank ",
                                                     rank, " (shape ", got, "), expected 1 (shape ",
                                                     spec.expected, ") or 2 with one column"));
    }
    const uint64_t r = dims[0];
    const uint64_t c = rank == 2 ? dims[1] : 1;
    if (r > kMaxElements || c > kMaxElements || (c != 0 && r > kMaxElements / c)) {
      return absl::ResourceExhaustedError(absl::StrCat(path_, ": key '", spec.key, "' has shape ",
                                                       got, ", more than ", kMaxElements,
                                                       " elements"));
    }
    // r·c ≤ 2^32 and bytes_per_element ≤ 17: no overflow.
    const int64_t bytes = static_cast<int64_t>(r * c) * bytes_per_element;
    if (bytes > budget_left_) {
      return absl::ResourceExhaustedError(
          absl::StrCat(path_, ": key '", spec.key, "' has shape ", got, " (", MiB(bytes),
                       " MiB to read), past the read budget of ", MiB(budget_), " MiB (",
                       MiB(budget_ - budget_left_), " MiB taken by the keys before it)"));
    }
    budget_left_ -= bytes;
    *rows = static_cast<int64_t>(r);
    *cols = spec.shape == Shape::kMatrix ? static_cast<int64_t>(c) : 1;
    return absl::OkStatus();
  }

  static std::string MiB(int64_t bytes) {
    return absl::StrFormat("%.1f", static_cast<double>(bytes) / (1 << 20));
  }

  const std::string& path_;
  H5::H5File& file_;
  std::string& current_key_;
  int64_t budget_left_;
  const int64_t budget_;
};

constexpr KeySpec kObservations{"observations", Shape::kMatrix, "[N, obs_dim]"};
constexpr KeySpec kActions{"actions", Shape::kMatrix, "[N, action_dim]"};
constexpr KeySpec kRewards{"rewards", Shape::kVector, "[N]"};
constexpr KeySpec kTerminals{"terminals", Shape::kVector, "[N]"};
constexpr KeySpec kTimeouts{"timeouts", Shape::kVector, "[N]"};
constexpr KeySpec kNextObservations{"next_observations", Shape::kMatrix, "[N, obs_dim]"};
constexpr KeySpec kGoal{"infos/goal", Shape::kMatrix, "[N, goal_dim]"};
constexpr KeySpec kQpos{"infos/qpos", Shape::kMatrix, "[N, nq]"};
constexpr KeySpec kQvel{"infos/qvel", Shape::kMatrix, "[N, nv]"};
constexpr KeySpec kActionLogProbs{"infos/action_log_probs", Shape::kVector, "[N]"};

// Reads an optional matrix key into `out` (left empty when absent).
absl::Status ReadOptionalMatrix(FileReader& reader, const KeySpec& spec, FloatMatrix* out) {
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> ds, reader.Open(spec, /*required=*/false));
  if (!ds.has_value()) return absl::OkStatus();
  return reader.ReadFloats(spec, *ds, out);
}

absl::Status ReadAllKeys(FileReader& reader, Dataset* d) {
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> obs, reader.Open(kObservations, true));
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> act, reader.Open(kActions, true));
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> rew, reader.Open(kRewards, true));
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> term, reader.Open(kTerminals, true));
  RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(kObservations, *obs, &d->observations));
  RTDIFF_RETURN_IF_ERROR(reader.ReadFloats(kActions, *act, &d->actions));
  RTDIFF_RETURN_IF_ERROR(reader.ReadFloatVector(kRewards, *rew, &d->rewards));
  RTDIFF_RETURN_IF_ERROR(reader.ReadFlags(kTerminals, *term, &d->terminals));
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> timeouts, reader.Open(kTimeouts, false));
  if (timeouts.has_value()) {
    RTDIFF_RETURN_IF_ERROR(reader.ReadFlags(kTimeouts, *timeouts, &d->timeouts));
  } else {
    // Old D4RL files have no timeouts key; they mean "no time-limit truncations".
    d->timeouts.assign(d->terminals.size(), 0);
  }
  RTDIFF_RETURN_IF_ERROR(ReadOptionalMatrix(reader, kNextObservations, &d->next_observations));
  RTDIFF_RETURN_IF_ERROR(ReadOptionalMatrix(reader, kGoal, &d->goals));
  RTDIFF_RETURN_IF_ERROR(ReadOptionalMatrix(reader, kQpos, &d->qpos));
  RTDIFF_RETURN_IF_ERROR(ReadOptionalMatrix(reader, kQvel, &d->qvel));
  RTDIFF_ASSIGN_OR_RETURN(std::optional<H5::DataSet> log_probs,
                          reader.Open(kActionLogProbs, false));
  if (log_probs.has_value()) {
    RTDIFF_RETURN_IF_ERROR(
        reader.ReadFloatVector(kActionLogProbs, *log_probs, &d->action_log_probs));
  }
  return absl::OkStatus();
}

// Checks that `path` is an existing, readable, non-empty regular file.
absl::Status CheckReadablePath(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) {
    if (!ec || ec == std::errc::no_such_file_or_directory) {
      return absl::NotFoundError(absl::StrCat(path, ": no such file"));
    }
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot stat: ", ec.message()));
  }
  if (fs::is_directory(st)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is a directory, expected an HDF5 file"));
  }
  if (!fs::is_regular_file(st)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is not a regular file, expected an HDF5 file"));
  }
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot open for reading: ", std::strerror(errno)));
  }
  ::close(fd);
  if (fs::file_size(path, ec) == 0 && !ec) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": file is empty (0 bytes), expected an HDF5 file"));
  }
  return absl::OkStatus();
}

// The root string attribute `name`, or "" when absent or not a string. Throws H5::Exception.
std::string ReadStringAttribute(H5::H5File& file, const char* name) {
  H5::Group root = file.openGroup("/");
  if (!root.attrExists(name)) return "";
  H5::Attribute attr = root.openAttribute(name);
  if (attr.getTypeClass() != H5T_STRING) return "";
  std::string value;
  attr.read(attr.getStrType(), value);
  return value;
}

// The root scalar numeric attribute `name`, or NaN when absent or not a number. Throws
// H5::Exception.
double ReadNumberAttribute(H5::H5File& file, const char* name) {
  H5::Group root = file.openGroup("/");
  if (!root.attrExists(name)) return std::numeric_limits<double>::quiet_NaN();
  H5::Attribute attr = root.openAttribute(name);
  const H5T_class_t type = attr.getTypeClass();
  if ((type != H5T_FLOAT && type != H5T_INTEGER) || attr.getSpace().getSimpleExtentNpoints() != 1) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  double value = 0;
  attr.read(H5::PredType::NATIVE_DOUBLE, &value);
  return value;
}

absl::StatusOr<Dataset> ReadLocked(const std::string& path, int64_t max_bytes) {
  RTDIFF_RETURN_IF_ERROR(CheckReadablePath(path));
  ScopedSilenceHdf5 silence;
  bool opened = false;
  std::string key;
  try {
    if (!H5::H5File::isHdf5(path)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": not an HDF5 file (no HDF5 signature found)"));
    }
    H5::H5File file(path, H5F_ACC_RDONLY);
    opened = true;
    Dataset d;
    FileReader reader(path, file, &key, max_bytes);
    RTDIFF_RETURN_IF_ERROR(ReadAllKeys(reader, &d));
    key = kD4rlEnvNameAttribute;
    d.env_name = ReadStringAttribute(file, kD4rlEnvNameAttribute);
    key = kD4rlLevelAttribute;
    d.level = ReadStringAttribute(file, kD4rlLevelAttribute);
    key = kD4rlBehaviorReturnAttribute;
    d.behavior_return = ReadNumberAttribute(file, kD4rlBehaviorReturnAttribute);
    key = kD4rlBehaviorScoreAttribute;
    d.behavior_normalized_score = ReadNumberAttribute(file, kD4rlBehaviorScoreAttribute);
    key.clear();
    file.close();
    RTDIFF_RETURN_IF_ERROR(ValidateDataset(d, path));
    return d;
  } catch (const H5::Exception& e) {
    const std::string detail = Hdf5Detail(e);
    if (!opened) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": cannot open as an HDF5 file (truncated or corrupt?): ", detail));
    }
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read ",
                                                   key.empty() ? "file" : "key '" + key + "'",
                                                   " (file truncated or corrupt?): ", detail));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat(path, ": out of memory reading ", key.empty() ? "file" : "key '" + key + "'"));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(
        path, ": error reading ", key.empty() ? "file" : "key '" + key + "'", ": ", e.what()));
  }
}

}  // namespace

absl::StatusOr<Dataset> ReadD4rlFile(const std::string& path, int64_t max_bytes) {
  if (max_bytes <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": read budget ", max_bytes, " bytes, expected > 0"));
  }
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  return ReadLocked(path, max_bytes);
}

absl::StatusOr<AuxiliaryArray> ReadAuxiliaryArray(const std::string& path, const std::string& key,
                                                  AuxiliaryArray::Type type, int64_t max_bytes) {
  std::lock_guard<std::mutex> lock(Hdf5Mutex());
  RTDIFF_RETURN_IF_ERROR(CheckReadablePath(path));
  ScopedSilenceHdf5 silence;
  try {
    if (!H5::H5File::isHdf5(path)) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": not an HDF5 file"));
    }
    H5::H5File file(path, H5F_ACC_RDONLY);
    const size_t slash = key.find('/');
    if (slash != std::string::npos && !file.nameExists(key.substr(0, slash))) {
      return absl::NotFoundError(absl::StrCat(path, ": missing key '", key, "'"));
    }
    if (!file.nameExists(key) || file.childObjType(key) != H5O_TYPE_DATASET) {
      return absl::NotFoundError(absl::StrCat(path, ": missing key '", key, "'"));
    }
    H5::DataSet ds = file.openDataSet(key);
    const H5T_class_t cls = ds.getTypeClass();
    H5::DataSpace space = ds.getSpace();
    if (space.getSimpleExtentNdims() != 1 || (cls != H5T_INTEGER && cls != H5T_FLOAT)) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": key '", key, "' is not a 1-D numeric array"));
    }
    hsize_t n = 0;
    space.getSimpleExtentDims(&n);
    const uint64_t element_bytes = type == AuxiliaryArray::Type::kInt64 ? 8 : 4;
    if (n > static_cast<uint64_t>(max_bytes) / element_bytes) {
      return absl::ResourceExhaustedError(absl::StrCat(path, ": key '", key, "' has ", n,
                                                       " elements, past the read budget of ",
                                                       max_bytes, " bytes"));
    }
    AuxiliaryArray out;
    out.key = key;
    out.type = type;
    if (type == AuxiliaryArray::Type::kInt64) {
      out.ints.resize(n);
      if (n > 0) ds.read(out.ints.data(), H5::PredType::NATIVE_INT64);
    } else {
      out.floats.resize(n);
      if (n > 0) ds.read(out.floats.data(), H5::PredType::NATIVE_FLOAT);
    }
    return out;
  } catch (const H5::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read key '", key, "': ", Hdf5Detail(e)));
  }
}

}  // namespace rtdiff
