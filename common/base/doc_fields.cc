#include "common/base/doc_fields.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace rtdiff {

using json = nlohmann::json;

namespace {

// nlohmann's DOM builder behind a nesting limit: the CBOR reader recurses once per level, so a
// small file of deeply nested arrays would otherwise overflow the stack. Returning false from a
// start_* event stops the reader there.
class DepthLimitedSax final : public nlohmann::json_sax<json> {
 public:
  explicit DepthLimitedSax(json& out) : dom_(out, /*allow_exceptions=*/false) {}
  bool too_deep() const { return too_deep_; }
  const std::string& error() const { return error_; }

  bool null() override { return dom_.null(); }
  bool boolean(bool v) override { return dom_.boolean(v); }
  bool number_integer(number_integer_t v) override { return dom_.number_integer(v); }
  bool number_unsigned(number_unsigned_t v) override { return dom_.number_unsigned(v); }
  bool number_float(number_float_t v, const string_t& s) override {
    return dom_.number_float(v, s);
  }
  bool string(string_t& v) override { return dom_.string(v); }
  bool binary(binary_t& v) override { return dom_.binary(v); }
  bool start_object(std::size_t n) override { return Enter() && dom_.start_object(n); }
  bool key(string_t& v) override { return dom_.key(v); }
  bool end_object() override {
    --depth_;
    return dom_.end_object();
  }
  bool start_array(std::size_t n) override { return Enter() && dom_.start_array(n); }
  bool end_array() override {
    --depth_;
    return dom_.end_array();
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception& e) override {
    error_ = e.what();
    return false;
  }

 private:
  bool Enter() {
    if (++depth_ > kMaxDocumentDepth) too_deep_ = true;
    return !too_deep_;
  }
  nlohmann::detail::json_sax_dom_parser<json> dom_;
  int depth_ = 0;
  bool too_deep_ = false;
  std::string error_;
};

// "<source>: not valid JSON: ..." / "<source>: not a valid (or a truncated) CBOR document: ...".
std::string Unparsable(const std::string& source, const char* what, const std::string& detail) {
  return std::string(what) == "JSON"
             ? absl::StrCat(source, ": not valid JSON: ", detail)
             : absl::StrCat(source, ": not a valid (or a truncated) ", what, " document: ", detail);
}

absl::StatusOr<json> ParseLimited(const std::string& bytes, nlohmann::json::input_format_t format,
                                  const std::string& source, const char* what) {
  json out;
  DepthLimitedSax sax(out);
  bool ok = false;
  try {
    ok = json::sax_parse(bytes.begin(), bytes.end(), &sax, format, /*strict=*/true);
  } catch (const json::exception& e) {
    // The DOM builder throws for sizes it cannot hold (e.g. a CBOR map claiming 2^64 entries).
    return absl::FailedPreconditionError(Unparsable(source, what, e.what()));
  }
  if (sax.too_deep()) {
    return absl::FailedPreconditionError(
        absl::StrCat(source, ": ", what, " nested deeper than ", kMaxDocumentDepth, " levels"));
  }
  if (!ok || !sax.error().empty()) {
    return absl::FailedPreconditionError(Unparsable(source, what, sax.error()));
  }
  return out;
}

}  // namespace

absl::StatusOr<json> ParseCbor(const std::string& bytes, const std::string& source) {
  return ParseLimited(bytes, nlohmann::json::input_format_t::cbor, source, "CBOR");
}

absl::StatusOr<json> ParseJson(const std::string& text, const std::string& source) {
  return ParseLimited(text, nlohmann::json::input_format_t::json, source, "JSON");
}

DocFields::DocFields(std::string source, const json& root, std::string prefix)
    : source_(std::move(source)), root_(root), prefix_(std::move(prefix)) {}

absl::Status DocFields::Error(const std::string& what) const {
  return absl::FailedPreconditionError(absl::StrCat(source_, ": ", what));
}

absl::Status DocFields::FieldError(const std::string& field, const std::string& what) const {
  return Error(absl::StrCat("field '", prefix_, field, "' ", what));
}

absl::Status DocFields::TypeError(const std::string& field, const char* expected,
                                  const json& got) const {
  // Described, not dumped, when large; a string is shown with invalid UTF-8 replaced (a plain
  // dump() throws on it: a fuzzed OOD-detector file did that and terminated the worker).
  std::string shown;
  if (got.is_binary()) {
    shown = "a byte string";
  } else if (got.is_array()) {
    shown = absl::StrCat("an array of ", got.size(), " elements");
  } else if (got.is_object()) {
    shown = absl::StrCat("a map of ", got.size(), " entries");
  } else {
    shown = got.dump(-1, ' ', false, json::error_handler_t::replace);
  }
  if (shown.size() > 40) shown = shown.substr(0, 40) + "...";
  return FieldError(field, absl::StrCat("must be ", expected, ", got ", shown));
}

absl::StatusOr<const json*> DocFields::Get(const std::string& field) const {
  const json* node = &root_;
  for (const absl::string_view key : absl::StrSplit(field, '.')) {
    if (!node->is_object()) return FieldError(field, "is missing");
    const auto it = node->find(std::string(key));
    if (it == node->end()) return FieldError(field, "is missing");
    node = &*it;
  }
  return node;
}

absl::StatusOr<std::string> DocFields::String(const std::string& field) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  if (!(*v)->is_string()) return TypeError(field, "a string", **v);
  return (*v)->get<std::string>();
}

absl::StatusOr<bool> DocFields::Bool(const std::string& field) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  if (!(*v)->is_boolean()) return TypeError(field, "true or false", **v);
  return (*v)->get<bool>();
}

absl::StatusOr<int64_t> DocFields::Int(const std::string& field, int64_t min, int64_t max) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  const json& x = **v;
  if (!x.is_number_integer() ||
      (x.is_number_unsigned() && x.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX))) {
    return TypeError(field, "an integer", x);
  }
  const int64_t value = x.get<int64_t>();
  if (value < min || value > max) {
    return FieldError(field, absl::StrCat("must be in [", min, ", ", max, "], got ", value));
  }
  return value;
}

absl::StatusOr<uint64_t> DocFields::Uint(const std::string& field) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  if (!(*v)->is_number_unsigned()) return TypeError(field, "an integer >= 0", **v);
  return (*v)->get<uint64_t>();
}

absl::StatusOr<double> DocFields::Number(const std::string& field, bool null_is_nan) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  if (null_is_nan && (*v)->is_null()) return std::nan("");
  if (!(*v)->is_number()) return TypeError(field, "a number", **v);
  const double x = (*v)->get<double>();
  if (!std::isfinite(x)) return FieldError(field, "must be finite");
  return x;
}

absl::StatusOr<std::vector<double>> DocFields::Doubles(const std::string& field,
                                                       int64_t size) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  const json& a = **v;
  if (!a.is_array()) return TypeError(field, "an array of numbers", a);
  if (size >= 0 && static_cast<int64_t>(a.size()) != size) {
    return FieldError(field, absl::StrCat("has ", a.size(), " values, expected ", size));
  }
  std::vector<double> out;
  out.reserve(a.size());
  for (const json& x : a) {
    if (!x.is_number()) return TypeError(field, "an array of numbers", a);
    out.push_back(x.get<double>());
    if (!std::isfinite(out.back())) return FieldError(field, "holds a non-finite value");
  }
  return out;
}

absl::StatusOr<std::string> DocFields::Bytes(const std::string& field) const {
  absl::StatusOr<const json*> v = Get(field);
  if (!v.ok()) return v.status();
  if (!(*v)->is_binary()) return TypeError(field, "a byte string", **v);
  const std::vector<uint8_t>& bytes = (*v)->get_binary();
  return std::string(bytes.begin(), bytes.end());
}

absl::Status DocFields::ExpectFormat(const std::string& tag, int64_t version) const {
  absl::StatusOr<std::string> format = String("format");
  if (!format.ok()) return format.status();
  if (*format != tag) {
    return FieldError("format", absl::StrCat("is '", *format, "', expected '", tag, "'"));
  }
  absl::StatusOr<int64_t> got = Int("version");
  if (!got.ok()) return got.status();
  if (*got != version) {
    return FieldError(
        "version", absl::StrCat("is ", *got, ", not supported (this build reads ", version, ")"));
  }
  return absl::OkStatus();
}

}  // namespace rtdiff
