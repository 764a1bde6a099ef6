#include "common/data/npz_file.h"

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "common/base/durable_file.h"
#include "common/base/status_macros.h"

namespace rtdiff {
namespace {

constexpr uint32_t kLocalHeader = 0x04034b50;
constexpr uint32_t kCentralHeader = 0x02014b50;
constexpr uint32_t kEndOfCentralDirectory = 0x06054b50;
constexpr uint32_t kZip64EndOfCentralDirectory = 0x06064b50;
constexpr uint32_t kZip64Locator = 0x07064b50;
constexpr uint16_t kZip64ExtraId = 0x0001;
constexpr uint16_t kDosDate19800101 = 0x0021;

// ---------------------------------------------------------------------------------------------
// Little-endian byte access, bounds-checked by the callers.

uint64_t Le(const std::string& b, size_t at, int bytes) {
  uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

void PutLe(std::string* out, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

// ---------------------------------------------------------------------------------------------
// Writing: .npy v1.0 entries in a stored (uncompressed) zip, as np.savez.

std::string NpyFloat32(const float* data, int64_t rows, int64_t cols, bool matrix) {
  std::string header = absl::StrCat("{'descr': '<f4', 'fortran_order': False, 'shape': (", rows,
                                    matrix ? absl::StrCat(", ", cols, "), }") : ",), }");
  // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64 and
  // ended by '\n', as numpy aligns it.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string npy("\x93NUMPY\x01\x00", 8);
  PutLe(&npy, header.size(), 2);
  npy += header;
  npy.append(reinterpret_cast<const char*>(data),
             static_cast<size_t>(rows * (matrix ? cols : 1)) * sizeof(float));
  return npy;
}

struct ZipEntryOut {
  std::string name;
  uint32_t crc = 0;
  uint64_t size = 0;
  uint64_t offset = 0;
};

void AppendStoredEntry(std::string* zip, std::vector<ZipEntryOut>* entries, const std::string& name,
                       const std::string& content) {
  ZipEntryOut e{name, 0, content.size(), zip->size()};
  e.crc = static_cast<uint32_t>(
      crc32(0L, reinterpret_cast<const Bytef*>(content.data()), static_cast<uInt>(content.size())));
  PutLe(zip, kLocalHeader, 4);
  PutLe(zip, 20, 2);  // version needed
  PutLe(zip, 0, 2);   // flags
  PutLe(zip, 0, 2);   // method: stored
  PutLe(zip, 0, 2);   // time
  PutLe(zip, kDosDate19800101, 2);
  PutLe(zip, e.crc, 4);
  PutLe(zip, e.size, 4);
  PutLe(zip, e.size, 4);
  PutLe(zip, name.size(), 2);
  PutLe(zip, 0, 2);  // extra
  *zip += name;
  *zip += content;
  entries->push_back(std::move(e));
}

void AppendCentralDirectory(std::string* zip, const std::vector<ZipEntryOut>& entries) {
  const uint64_t start = zip->size();
  for (const ZipEntryOut& e : entries) {
    PutLe(zip, kCentralHeader, 4);
    PutLe(zip, 20, 2);  // made by
    PutLe(zip, 20, 2);  // needed
    PutLe(zip, 0, 2);
    PutLe(zip, 0, 2);
    PutLe(zip, 0, 2);
    PutLe(zip, kDosDate19800101, 2);
    PutLe(zip, e.crc, 4);
    PutLe(zip, e.size, 4);
    PutLe(zip, e.size, 4);
    PutLe(zip, e.name.size(), 2);
    PutLe(zip, 0, 2);  // extra
    PutLe(zip, 0, 2);  // comment
    PutLe(zip, 0, 2);  // disk
    PutLe(zip, 0, 2);  // internal attributes
    PutLe(zip, 0, 4);  // external attributes
    PutLe(zip, e.offset, 4);
    *zip += e.name;
  }
  const uint64_t size = zip->size() - start;
  PutLe(zip, kEndOfCentralDirectory, 4);
  PutLe(zip, 0, 2);
  PutLe(zip, 0, 2);
  PutLe(zip, entries.size(), 2);
  PutLe(zip, entries.size(), 2);
  PutLe(zip, size, 4);
  PutLe(zip, start, 4);
  PutLe(zip, 0, 2);
}

// ---------------------------------------------------------------------------------------------
// Reading.

struct ZipEntry {
  std::string name;
  uint16_t method = 0;
  uint32_t crc = 0;
  uint64_t compressed = 0, size = 0, local_offset = 0;
};

class NpzReader {
 public:
  NpzReader(const std::string& bytes, const std::string& source, int64_t budget)
      : b_(bytes), source_(source), budget_left_(budget), budget_(budget) {}

  absl::Status ReadDirectory(std::map<std::string, ZipEntry>* entries) const {
    if (b_.size() < 22) return Error("not a zip archive (too short for an end record)");
    // The end record is the last 22 bytes plus a comment of at most 65535.
    size_t eocd = std::string::npos;
    const size_t lowest = b_.size() > 22 + 65535 ? b_.size() - 22 - 65535 : 0;
    for (size_t at = b_.size() - 22 + 1; at-- > lowest;) {
      if (Le(b_, at, 4) == kEndOfCentralDirectory) {
        eocd = at;
        break;
      }
    }
    if (eocd == std::string::npos) return Error("not a zip archive (no end of central directory)");
    uint64_t count = Le(b_, eocd + 10, 2);
    uint64_t cd_size = Le(b_, eocd + 12, 4);
    uint64_t cd_offset = Le(b_, eocd + 16, 4);
    if (count == 0xffff || cd_size == 0xffffffff || cd_offset == 0xffffffff) {
      if (eocd < 20 || Le(b_, eocd - 20, 4) != kZip64Locator) {
        return Error("zip64 sizes without a zip64 end-of-directory locator");
      }
      const uint64_t z64 = Le(b_, eocd - 20 + 8, 8);
      if (z64 > b_.size() || b_.size() - z64 < 56 ||
          Le(b_, z64, 4) != kZip64EndOfCentralDirectory) {
        return Error("a zip64 end-of-directory record outside the file");
      }
      count = Le(b_, z64 + 32, 8);
      cd_size = Le(b_, z64 + 40, 8);
      cd_offset = Le(b_, z64 + 48, 8);
    }
    if (cd_offset > b_.size() || cd_size > b_.size() - cd_offset) {
      return Error("the central directory lies outside the file");
    }
    size_t at = cd_offset;
    const size_t end = cd_offset + cd_size;
    for (uint64_t i = 0; i < count; ++i) {
      if (end - at < 46 || Le(b_, at, 4) != kCentralHeader) {
        return Error(absl::StrCat("central directory entry ", i, " is malformed"));
      }
      ZipEntry e;
      e.method = static_cast<uint16_t>(Le(b_, at + 10, 2));
      e.crc = static_cast<uint32_t>(Le(b_, at + 16, 4));
      e.compressed = Le(b_, at + 20, 4);
      e.size = Le(b_, at + 24, 4);
      const size_t name_len = Le(b_, at + 28, 2);
      const size_t extra_len = Le(b_, at + 30, 2);
      const size_t comment_len = Le(b_, at + 32, 2);
      e.local_offset = Le(b_, at + 42, 4);
      if (end - at - 46 < name_len + extra_len + comment_len) {
        return Error(absl::StrCat("central directory entry ", i, " runs past the directory"));
      }
      e.name = b_.substr(at + 46, name_len);
      // Zip64 extra field: the 64-bit values of the 32-bit fields that are 0xffffffff, in order.
      size_t x = at + 46 + name_len;
      const size_t x_end = x + extra_len;
      while (x_end - x >= 4) {
        const uint16_t id = static_cast<uint16_t>(Le(b_, x, 2));
        const size_t len = Le(b_, x + 2, 2);
        if (x_end - x - 4 < len) break;
        if (id == kZip64ExtraId) {
          size_t y = x + 4;
          auto take = [&](uint64_t* field) {
            if (*field == 0xffffffff && x + 4 + len - y >= 8) {
              *field = Le(b_, y, 8);
              y += 8;
            }
          };
          take(&e.size);
          take(&e.compressed);
          take(&e.local_offset);
        }
        x += 4 + len;
      }
      at += 46 + name_len + extra_len + comment_len;
      (*entries)[e.name] = std::move(e);
    }
    return absl::OkStatus();
  }

  // The decompressed content of `e`, checked against its CRC, charged to the budget.
  absl::StatusOr<std::string> Content(const ZipEntry& e) {
    if (e.size > static_cast<uint64_t>(budget_left_)) {
      return absl::ResourceExhaustedError(absl::StrCat(
          source_, ": entry '", e.name, "' is ", e.size, " bytes, past the read budget of ",
          budget_, " bytes (", budget_ - budget_left_, " taken by the entries before it)"));
    }
    const uint64_t at = e.local_offset;
    if (at > b_.size() || b_.size() - at < 30 || Le(b_, at, 4) != kLocalHeader) {
      return EntryError(e, "has no local header where the directory says");
    }
    const uint64_t data = at + 30 + Le(b_, at + 26, 2) + Le(b_, at + 28, 2);
    if (data > b_.size() || e.compressed > b_.size() - data) {
      return EntryError(e, "runs past the end of the file (truncated?)");
    }
    std::string out;
    if (e.method == 0) {
      if (e.compressed != e.size) return EntryError(e, "is stored with two different sizes");
      out = b_.substr(data, e.size);
    } else if (e.method == 8) {
      out.resize(e.size);
      z_stream z{};
      if (inflateInit2(&z, -MAX_WBITS) != Z_OK) return EntryError(e, "cannot start zlib");
      z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(b_.data() + data));
      z.avail_in = static_cast<uInt>(std::min<uint64_t>(e.compressed, UINT32_MAX));
      z.next_out = reinterpret_cast<Bytef*>(out.data());
      z.avail_out = static_cast<uInt>(std::min<uint64_t>(e.size, UINT32_MAX));
      const int rc = inflate(&z, Z_FINISH);
      const uint64_t produced = z.total_out;
      inflateEnd(&z);
      if (rc != Z_STREAM_END || produced != e.size) {
        return EntryError(e, absl::StrCat("does not inflate to its ", e.size, " bytes (zlib ", rc,
                                          ", ", produced, " bytes)"));
      }
    } else {
      return EntryError(e, absl::StrCat("uses compression method ", e.method,
                                        ", expected 0 (stored) or 8 (deflate)"));
    }
    const uint32_t crc = static_cast<uint32_t>(
        crc32(0L, reinterpret_cast<const Bytef*>(out.data()), static_cast<uInt>(out.size())));
    if (crc != e.crc) return EntryError(e, "fails its CRC-32 check (corrupt)");
    budget_left_ -= static_cast<int64_t>(e.size);
    return out;
  }

  absl::Status Error(const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(source_, ": ", what));
  }
  absl::Status EntryError(const ZipEntry& e, const std::string& what) const {
    return Error(absl::StrCat("entry '", e.name, "' ", what));
  }

 private:
  const std::string& b_;
  const std::string& source_;
  int64_t budget_left_;
  const int64_t budget_;
};

// A parsed .npy array converted to float32 (values row-major).
struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> values;
};

// The value of `key` in a numpy header dict ("{'descr': '<f4', 'fortran_order': False, 'shape':
// (3, 4), }"), as its raw text.
std::optional<std::string> HeaderValue(absl::string_view dict, absl::string_view key) {
  const std::string quoted = absl::StrCat("'", key, "':");
  const size_t at = dict.find(quoted);
  if (at == absl::string_view::npos) return std::nullopt;
  absl::string_view rest = absl::StripLeadingAsciiWhitespace(dict.substr(at + quoted.size()));
  if (absl::ConsumePrefix(&rest, "'")) {
    const size_t close = rest.find('\'');
    if (close == absl::string_view::npos) return std::nullopt;
    return std::string(rest.substr(0, close));
  }
  if (absl::ConsumePrefix(&rest, "(")) {
    const size_t close = rest.find(')');
    if (close == absl::string_view::npos) return std::nullopt;
    return std::string(rest.substr(0, close));
  }
  const size_t comma = rest.find_first_of(",}");
  return std::string(absl::StripAsciiWhitespace(rest.substr(0, comma)));
}

template <typename T>
void Convert(const char* data, size_t n, std::vector<float>* out) {
  out->resize(n);
  for (size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, data + i * sizeof(T), sizeof(T));
    (*out)[i] = static_cast<float>(v);
  }
}

absl::StatusOr<NpyArray> ParseNpy(const std::string& npy, const std::string& where) {
  auto bad = [&](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(where, " ", what));
  };
  if (npy.size() < 10 || npy.compare(0, 6, "\x93NUMPY") != 0) {
    return bad("is not a .npy array (no \\x93NUMPY magic)");
  }
  const int major = static_cast<unsigned char>(npy[6]);
  size_t header_len = 0;
  size_t header_at = 0;
  if (major == 1) {
    header_len = Le(npy, 8, 2);
    header_at = 10;
  } else if ((major == 2 || major == 3) && npy.size() >= 12) {
    header_len = Le(npy, 8, 4);
    header_at = 12;
  } else {
    return bad(absl::StrCat("has .npy format version ", major, ", expected 1, 2 or 3"));
  }
  if (header_len > npy.size() - header_at) return bad("has a header past its end");
  const absl::string_view dict(npy.data() + header_at, header_len);
  const std::optional<std::string> descr = HeaderValue(dict, "descr");
  const std::optional<std::string> order = HeaderValue(dict, "fortran_order");
  const std::optional<std::string> shape_text = HeaderValue(dict, "shape");
  if (!descr || !order || !shape_text) {
    return bad(absl::StrCat("has a header without descr, fortran_order and shape: ", dict));
  }
  if (*order != "False") return bad("is in Fortran order, expected C order");
  NpyArray a;
  uint64_t elements = 1;
  for (absl::string_view part : absl::StrSplit(*shape_text, ',', absl::SkipWhitespace())) {
    int64_t d = 0;
    if (!absl::SimpleAtoi(part, &d) || d < 0 || d > (int64_t{1} << 40)) {
      return bad(absl::StrCat("has shape (", *shape_text, "), expected non-negative sizes"));
    }
    a.shape.push_back(d);
    if (d != 0 && elements > (uint64_t{1} << 40) / static_cast<uint64_t>(d)) {
      return bad(absl::StrCat("has shape (", *shape_text, "), too many elements"));
    }
    elements *= static_cast<uint64_t>(d);
  }
  const std::string& t = *descr;
  const char order_char = t.empty() ? '?' : t[0];
  const std::string kind = t.size() > 1 ? t.substr(1) : "";
  if (order_char == '>' && kind != "b1" && kind != "u1" && kind != "i1") {
    return bad(absl::StrCat("has big-endian dtype '", t, "', expected little-endian"));
  }
  static const std::map<std::string, size_t> kSizes = {{"f4", 4}, {"f8", 8}, {"b1", 1}, {"u1", 1},
                                                       {"i1", 1}, {"i2", 2}, {"u2", 2}, {"i4", 4},
                                                       {"u4", 4}, {"i8", 8}, {"u8", 8}};
  const auto size = kSizes.find(kind);
  if ((order_char != '<' && order_char != '|' && order_char != '=') || size == kSizes.end()) {
    return bad(absl::StrCat("has dtype '", t, "', expected a float, integer or bool type"));
  }
  const size_t data_at = header_at + header_len;
  if ((npy.size() - data_at) / size->second < elements ||
      npy.size() - data_at != elements * size->second) {
    return bad(absl::StrCat("holds ", npy.size() - data_at, " data bytes, expected ",
                            elements * size->second, " for shape (", *shape_text, ") of '", t,
                            "'"));
  }
  const char* p = npy.data() + data_at;
  const size_t n = static_cast<size_t>(elements);
  if (kind == "f4") {
    a.values.resize(n);
    if (n > 0) std::memcpy(a.values.data(), p, n * 4);
  } else if (kind == "f8") {
    Convert<double>(p, n, &a.values);
  } else if (kind == "b1" || kind == "u1") {
    Convert<uint8_t>(p, n, &a.values);
  } else if (kind == "i1") {
    Convert<int8_t>(p, n, &a.values);
  } else if (kind == "i2") {
    Convert<int16_t>(p, n, &a.values);
  } else if (kind == "u2") {
    Convert<uint16_t>(p, n, &a.values);
  } else if (kind == "i4") {
    Convert<int32_t>(p, n, &a.values);
  } else if (kind == "u4") {
    Convert<uint32_t>(p, n, &a.values);
  } else if (kind == "i8") {
    Convert<int64_t>(p, n, &a.values);
  } else {
    Convert<uint64_t>(p, n, &a.values);
  }
  return a;
}

std::string ShapeText(const std::vector<int64_t>& shape) {
  return shape.size() == 1 ? absl::StrCat("(", shape[0], ",)")
                           : absl::StrCat("(", absl::StrJoin(shape, ", "), ")");
}

}  // namespace

bool IsNpzPath(const std::string& path) { return absl::EndsWithIgnoreCase(path, ".npz"); }

absl::Status WriteNpzDataset(const std::string& path, const Dataset& d) {
  RTDIFF_RETURN_IF_ERROR(ValidateDataset(d, path));
  if (d.next_observations.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": the npz layout needs next_observations, the dataset has none"));
  }
  const int64_t n = d.size();
  if (static_cast<uint64_t>(n) * static_cast<uint64_t>(std::max(d.obs_dim(), d.action_dim())) * 4 >=
      0xffffffffULL - 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": an array past 4 GiB needs zip64, which this writer does not do"));
  }
  std::vector<float> terminals(d.terminals.begin(), d.terminals.end());
  std::vector<float> timeouts(d.timeouts.begin(), d.timeouts.end());
  std::string zip;
  std::vector<ZipEntryOut> entries;
  AppendStoredEntry(&zip, &entries, "observations.npy",
                    NpyFloat32(d.observations.data.data(), n, d.obs_dim(), true));
  AppendStoredEntry(&zip, &entries, "actions.npy",
                    NpyFloat32(d.actions.data.data(), n, d.action_dim(), true));
  AppendStoredEntry(&zip, &entries, "rewards.npy", NpyFloat32(d.rewards.data(), n, 1, false));
  AppendStoredEntry(&zip, &entries, "next_observations.npy",
                    NpyFloat32(d.next_observations.data.data(), n, d.obs_dim(), true));
  AppendStoredEntry(&zip, &entries, "terminals.npy", NpyFloat32(terminals.data(), n, 1, false));
  AppendStoredEntry(&zip, &entries, "timeouts.npy", NpyFloat32(timeouts.data(), n, 1, false));
  AppendCentralDirectory(&zip, entries);
  const std::string tmp = absl::StrCat(path, ".tmp.", ::getpid());
  if (absl::Status s = WriteFileDurably(tmp, zip); !s.ok()) {
    std::remove(tmp.c_str());
    return s;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    return IoError(path, "rename", err);
  }
  return absl::OkStatus();
}

absl::StatusOr<Dataset> ReadNpzDataset(const std::string& path, int64_t max_bytes) {
  RTDIFF_ASSIGN_OR_RETURN(const std::string bytes, ReadFileBytes(path));
  return ParseNpzDataset(bytes, path, max_bytes);
}

absl::StatusOr<Dataset> ParseNpzDataset(const std::string& bytes, const std::string& source,
                                        int64_t max_bytes) {
  NpzReader reader(bytes, source, max_bytes);
  std::map<std::string, ZipEntry> entries;
  RTDIFF_RETURN_IF_ERROR(reader.ReadDirectory(&entries));
  // Each key: its array, checked to be [N] / [N, 1] (vector) or [N, d] (matrix).
  int64_t n = -1;
  auto read = [&](const std::string& key, bool matrix, bool required,
                  NpyArray* out) -> absl::StatusOr<bool> {
    const std::string name = key + ".npy";
    const auto it = entries.find(name);
    if (it == entries.end()) {
      if (!required) return false;
      std::vector<std::string> present;
      for (const auto& [entry, e] : entries) present.push_back(entry);
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": key '", key, "' is missing (no entry ", name,
          "); the archive has: ", present.empty() ? "nothing" : absl::StrJoin(present, ", ")));
    }
    RTDIFF_ASSIGN_OR_RETURN(const std::string npy, reader.Content(it->second));
    const std::string where = absl::StrCat(source, ": entry '", name, "'");
    RTDIFF_ASSIGN_OR_RETURN(*out, ParseNpy(npy, where));
    const std::vector<int64_t>& s = out->shape;
    const bool ok = matrix ? s.size() == 2 : (s.size() == 1 || (s.size() == 2 && s[1] == 1));
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, " has shape ", ShapeText(s), ", expected ", matrix ? "(N, d)" : "(N,) or (N, 1)"));
    }
    if (n < 0) n = s[0];
    if (s[0] != n) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " has ", s[0], " rows, expected ", n, " (the rows of observations)"));
    }
    return true;
  };
  NpyArray obs, act, rew, next, term, timeouts;
  RTDIFF_RETURN_IF_ERROR(read("observations", true, true, &obs).status());
  RTDIFF_RETURN_IF_ERROR(read("actions", true, true, &act).status());
  RTDIFF_RETURN_IF_ERROR(read("rewards", false, true, &rew).status());
  RTDIFF_RETURN_IF_ERROR(read("next_observations", true, true, &next).status());
  RTDIFF_RETURN_IF_ERROR(read("terminals", false, true, &term).status());
  RTDIFF_ASSIGN_OR_RETURN(const bool has_timeouts, read("timeouts", false, false, &timeouts));

  Dataset d;
  auto matrix = [](NpyArray& a) {
    FloatMatrix m;
    m.rows = a.shape[0];
    m.cols = a.shape[1];
    m.data = std::move(a.values);
    return m;
  };
  d.observations = matrix(obs);
  d.actions = matrix(act);
  d.next_observations = matrix(next);
  d.rewards = std::move(rew.values);
  auto flags = [&](const std::string& key, const std::vector<float>& v,
                   std::vector<uint8_t>* out) -> absl::Status {
    out->resize(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
      if (v[i] != 0.0f && v[i] != 1.0f) {
        return absl::InvalidArgumentError(absl::StrCat(source, ": key '", key, "' holds ", v[i],
                                                       " at row ", i, ", expected 0 or 1"));
      }
      (*out)[i] = v[i] == 1.0f ? 1 : 0;
    }
    return absl::OkStatus();
  };
  RTDIFF_RETURN_IF_ERROR(flags("terminals", term.values, &d.terminals));
  if (has_timeouts) {
    RTDIFF_RETURN_IF_ERROR(flags("timeouts", timeouts.values, &d.timeouts));
  } else {
    d.timeouts.assign(d.terminals.size(), 0);
  }
  RTDIFF_RETURN_IF_ERROR(ValidateDataset(d, source));
  return d;
}

}  // namespace rtdiff
