// DocFields: typed, bounds-checked reads of one parsed JSON or CBOR document (nlohmann::json) —
// the checkpoint manifest, the OOD detector and its feature map files. Fields are dotted paths
// from the document's root ("network.width"); every error is FAILED_PRECONDITION and names the
// source (a file path) and the field: "<source>: field 'network.width' must be an integer, got
// \"8\"".
//
// Thread-safety: immutable; refers to the document, which must outlive it.
#ifndef RTDIFF_COMMON_BASE_DOC_FIELDS_H_
#define RTDIFF_COMMON_BASE_DOC_FIELDS_H_

#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rtdiff {

// Arrays and objects nest at most this deep in a document ParseCbor / ParseJson accept (rtdiff's
// own files nest 3 levels); deeper is refused before the recursive reader can exhaust a stack.
inline constexpr int kMaxDocumentDepth = 64;

// The document in `bytes` (CBOR, strict) or `text` (JSON); FAILED_PRECONDITION naming `source`
// when it does not parse (a truncated file included) or nests deeper than kMaxDocumentDepth.
[[nodiscard]] absl::StatusOr<nlohmann::json> ParseCbor(const std::string& bytes,
                                                       const std::string& source);
[[nodiscard]] absl::StatusOr<nlohmann::json> ParseJson(const std::string& text,
                                                       const std::string& source);

class DocFields {
 public:
  // `prefix` is prepended to field names in messages (e.g. "layers[2].").
  DocFields(std::string source, const nlohmann::json& root, std::string prefix = "");

  // "<source>: <what>" and "<source>: field '<prefix><field>' <what>".
  absl::Status Error(const std::string& what) const;
  absl::Status FieldError(const std::string& field, const std::string& what) const;

  absl::StatusOr<const nlohmann::json*> Get(const std::string& field) const;
  bool Has(const std::string& field) const { return Get(field).ok(); }
  absl::StatusOr<std::string> String(const std::string& field) const;
  absl::StatusOr<bool> Bool(const std::string& field) const;
  absl::StatusOr<int64_t> Int(const std::string& field,
                              int64_t min = std::numeric_limits<int64_t>::min(),
                              int64_t max = std::numeric_limits<int64_t>::max()) const;
  absl::StatusOr<uint64_t> Uint(const std::string& field) const;
  // A finite number; with `null_is_nan`, null (how JSON writers store a non-finite value) reads
  // as NaN.
  absl::StatusOr<double> Number(const std::string& field, bool null_is_nan = false) const;
  // An array of finite numbers, of exactly `size` values unless `size` < 0.
  template <typename T>
  absl::StatusOr<std::vector<T>> Numbers(const std::string& field, int64_t size = -1) const;
  // A CBOR byte string.
  absl::StatusOr<std::string> Bytes(const std::string& field) const;
  // OK when field "format" is the string `tag` and "version" the integer `version` (the header of
  // every self-describing rtdiff file).
  absl::Status ExpectFormat(const std::string& tag, int64_t version) const;

 private:
  absl::Status TypeError(const std::string& field, const char* expected,
                         const nlohmann::json& got) const;
  absl::StatusOr<std::vector<double>> Doubles(const std::string& field, int64_t size) const;

  std::string source_;
  const nlohmann::json& root_;
  std::string prefix_;
};

template <typename T>
absl::StatusOr<std::vector<T>> DocFields::Numbers(const std::string& field, int64_t size) const {
  absl::StatusOr<std::vector<double>> values = Doubles(field, size);
  if (!values.ok()) return values.status();
  return std::vector<T>(values->begin(), values->end());
}

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_DOC_FIELDS_H_
