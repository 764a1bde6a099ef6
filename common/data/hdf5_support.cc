#include "common/data/hdf5_support.h"

#include <fcntl.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rtdiff::hdf5 {

namespace fs = std::filesystem;

std::mutex& Hdf5Mutex() {
  static std::mutex* mutex = new std::mutex;
  return *mutex;
}

ScopedSilenceHdf5::ScopedSilenceHdf5() {
  if (H5Eget_auto2(H5E_DEFAULT, &func_, &data_) < 0) {
    func_ = nullptr;
    data_ = nullptr;
  }
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

ScopedSilenceHdf5::~ScopedSilenceHdf5() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }

namespace {

herr_t CollectErrorDesc(unsigned /*n*/, const H5E_error2_t* err, void* client_data) {
  auto* out = static_cast<std::vector<std::string>*>(client_data);
  if (err != nullptr && err->desc != nullptr && err->desc[0] != '\0') out->push_back(err->desc);
  return 0;
}

}  // namespace

std::string Hdf5Detail(const H5::Exception& e) {
  std::vector<std::string> descs;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, CollectErrorDesc, &descs);
  if (!descs.empty()) return descs.front();
  std::string msg = e.getDetailMsg();
  return msg.empty() ? std::string("unknown HDF5 error") : msg;
}

std::string ShapeString(const std::vector<hsize_t>& dims) {
  return absl::StrCat("[", absl::StrJoin(dims, ", "), "]");
}

const char* TypeClassName(H5T_class_t c) {
  switch (c) {
    case H5T_INTEGER:
      return "integer";
    case H5T_FLOAT:
      return "float";
    case H5T_TIME:
      return "time";
    case H5T_STRING:
      return "string";
    case H5T_BITFIELD:
      return "bitfield";
    case H5T_OPAQUE:
      return "opaque";
    case H5T_COMPOUND:
      return "compound";
    case H5T_REFERENCE:
      return "reference";
    case H5T_ENUM:
      return "enum";
    case H5T_VLEN:
      return "variable-length";
    case H5T_ARRAY:
      return "array";
    default:
      return "unknown";
  }
}

H5::EnumType H5pyBoolType() {
  H5::EnumType type(H5::PredType::NATIVE_INT8);
  int8_t value = 0;
  type.insert("FALSE", &value);
  value = 1;
  type.insert("TRUE", &value);
  return type;
}

absl::Status ReadEnumValues(const H5::DataSet& ds, const std::string& what,
                            std::vector<int64_t>* values) {
  const H5::EnumType file_type = ds.getEnumType();
  const hid_t native_id = H5Tget_native_type(file_type.getId(), H5T_DIR_ASCEND);
  if (native_id < 0) throw H5::DataTypeIException("H5Tget_native_type", "no native type for enum");
  // The C++ wrapper takes its own reference to the id: release ours, or every read leaks a
  // type (tens of MiB over a Minari file's thousands of episodes).
  const H5::EnumType mem_type(native_id);
  H5Tclose(native_id);
  const H5::DataType base = mem_type.getSuper();
  if (base.getClass() != H5T_INTEGER) {
    return absl::InvalidArgumentError(
        absl::StrCat(what,
                     " is an enum over a non-integer type, expected bool (enum "
                     "{FALSE=0, TRUE=1})"));
  }
  const size_t size = base.getSize();
  const bool is_signed = H5Tget_sign(base.getId()) == H5T_SGN_2;
  if (size != 1 && size != 2 && size != 4 && size != 8) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " is an enum over a ", size, "-byte integer, expected 1, 2, 4 or 8"));
  }
  const size_t n = values->size();
  if (n == 0) return absl::OkStatus();
  std::vector<unsigned char> raw(n * size);
  ds.read(raw.data(), mem_type);
  for (size_t i = 0; i < n; ++i) {
    const unsigned char* p = raw.data() + i * size;
    int64_t v = 0;
    switch (size) {
      case 1: {
        int8_t s;
        uint8_t u;
        std::memcpy(&s, p, 1);
        std::memcpy(&u, p, 1);
        v = is_signed ? s : u;
        break;
      }
      case 2: {
        int16_t s;
        uint16_t u;
        std::memcpy(&s, p, 2);
        std::memcpy(&u, p, 2);
        v = is_signed ? s : u;
        break;
      }
      case 4: {
        int32_t s;
        uint32_t u;
        std::memcpy(&s, p, 4);
        std::memcpy(&u, p, 4);
        v = is_signed ? int64_t{s} : int64_t{u};
        break;
      }
      default: {
        int64_t s;
        uint64_t u;
        std::memcpy(&s, p, 8);
        std::memcpy(&u, p, 8);
        // An unsigned value above INT64_MAX is not 0/1 either way; clamp it.
        v = is_signed ? s : static_cast<int64_t>(std::min<uint64_t>(u, INT64_MAX));
        break;
      }
    }
    (*values)[i] = v;
  }
  return absl::OkStatus();
}

absl::Status FsyncPath(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) {
    return absl::InternalError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) {
    return absl::InternalError(absl::StrCat(path, ": fsync failed: ", std::strerror(err)));
  }
  return absl::OkStatus();
}

absl::Status CheckWritableDirectory(const std::string& path, std::string* dir) {
  const fs::path parent = fs::path(path).parent_path();
  *dir = parent.empty() ? std::string(".") : parent.string();
  std::error_code ec;
  const fs::file_status st = fs::status(*dir, ec);
  if (ec || !fs::exists(st)) {
    return absl::NotFoundError(
        absl::StrCat(path, ": cannot write: directory '", *dir, "' does not exist"));
  }
  if (!fs::is_directory(st)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot write: '", *dir, "' is not a directory"));
  }
  if (::access(dir->c_str(), W_OK | X_OK) != 0) {
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write: directory '", *dir,
                                                    "' is not writable: ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

}  // namespace rtdiff::hdf5
