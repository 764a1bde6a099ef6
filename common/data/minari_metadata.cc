#include "common/data/minari_metadata.h"

#include <H5Cpp.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/durable_file.h"
#include "common/base/status_macros.h"
#include "common/data/hdf5_support.h"
#include "common/data/minari_dataset.h"
#include "common/data/minari_layout.h"

namespace rtdiff::minari {

namespace fs = std::filesystem;
using hdf5::ScopedSilenceHdf5;
using Json = nlohmann::ordered_json;

namespace {

// Python's json.dumps writes infinite and NaN floats as the bare tokens Infinity, -Infinity and
// NaN, which are not JSON; quotes them (outside string literals) so a strict parser accepts the
// text. Bounds are not needed for the layout, so their values are never read back.
std::string QuoteNonFinite(const std::string& text) {
  std::string out;
  out.reserve(text.size() + 16);
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size()) {
        out += text[++i];
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      continue;
    }
    bool replaced = false;
    for (const char* token : {"-Infinity", "Infinity", "NaN"}) {
      const size_t len = std::strlen(token);
      if (text.compare(i, len, token) == 0) {
        absl::StrAppend(&out, "\"", token, "\"");
        i += len - 1;
        replaced = true;
        break;
      }
    }
    if (!replaced) out += c;
  }
  return out;
}

absl::StatusOr<Space> ParseSpace(const Json& j, const std::string& where) {
  auto bad = [&](const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", what));
  };
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string()) {
    return bad("expected a serialized space (an object with a string \"type\")");
  }
  const std::string type = j["type"].get<std::string>();
  Space s;
  if (type == "Box") {
    s.kind = Space::Kind::kBox;
    if (!j.contains("shape") || !j["shape"].is_array()) return bad("Box without a \"shape\" list");
    for (const Json& d : j["shape"]) {
      if (!d.is_number_integer() || d.get<int64_t>() < 0) {
        return bad(absl::StrCat("Box shape ", j["shape"].dump(), " is not a list of sizes"));
      }
      s.shape.push_back(d.get<int64_t>());
    }
    if (j.contains("dtype") && j["dtype"].is_string()) {
      const std::string dtype = j["dtype"].get<std::string>();
      const bool numeric = absl::StartsWith(dtype, "float") || absl::StartsWith(dtype, "int") ||
                           absl::StartsWith(dtype, "uint") || dtype == "bool";
      if (!numeric) {
        return bad(absl::StrCat("Box dtype '", dtype, "', expected a float, integer or bool type"));
      }
    }
    if (s.Columns() <= 0) return bad(absl::StrCat("Box shape ", j["shape"].dump(), " is empty"));
    return s;
  }
  if (type == "Discrete") {
    s.kind = Space::Kind::kDiscrete;
    return s;
  }
  if (type == "Dict" || type == "Tuple") {
    s.kind = type == "Dict" ? Space::Kind::kDict : Space::Kind::kTuple;
    if (!j.contains("subspaces")) return bad(absl::StrCat(type, " without \"subspaces\""));
    const Json& sub = j["subspaces"];
    if (s.kind == Space::Kind::kDict) {
      if (!sub.is_object() || sub.empty()) return bad("Dict subspaces must be a non-empty object");
      for (auto it = sub.begin(); it != sub.end(); ++it) {
        RTDIFF_ASSIGN_OR_RETURN(Space child,
                                ParseSpace(it.value(), absl::StrCat(where, ".", it.key())));
        s.children.emplace_back(it.key(), std::move(child));
      }
    } else {
      if (!sub.is_array() || sub.empty()) return bad("Tuple subspaces must be a non-empty list");
      for (size_t k = 0; k < sub.size(); ++k) {
        RTDIFF_ASSIGN_OR_RETURN(Space child, ParseSpace(sub[k], absl::StrCat(where, "[", k, "]")));
        s.children.emplace_back(absl::StrCat("_index_", k), std::move(child));
      }
    }
    return s;
  }
  return bad(absl::StrCat("space type '", type,
                          "' cannot be flattened (rtdiff reads Box, Discrete, Dict and Tuple)"));
}

bool IsBoxOfShape(const Space& s, std::initializer_list<int64_t> shape) {
  return s.kind == Space::Kind::kBox && s.shape == std::vector<int64_t>(shape);
}

// A Minari 0.4 file keeps its metadata in root attributes of main_data.hdf5.
bool HasMinari04Attributes(const std::string& main_path) {
  std::error_code ec;
  if (!fs::is_regular_file(main_path, ec)) return false;
  ScopedSilenceHdf5 silence;
  try {
    if (!H5::H5File::isHdf5(main_path)) return false;
    H5::H5File file(main_path, H5F_ACC_RDONLY);
    H5::Group root = file.openGroup("/");
    return root.attrExists("minari_version") || root.attrExists("total_episodes");
  } catch (const H5::Exception&) {
    return false;
  }
}

// A number, or NaN for JSON null / the quoted non-finite tokens.
std::optional<double> NumberOf(const Json& v) {
  if (v.is_number()) return v.get<double>();
  if (v.is_null()) return std::numeric_limits<double>::quiet_NaN();
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    if (s == "NaN") return std::numeric_limits<double>::quiet_NaN();
    if (s == "Infinity") return std::numeric_limits<double>::infinity();
    if (s == "-Infinity") return -std::numeric_limits<double>::infinity();
  }
  return std::nullopt;
}

}  // namespace

void FlattenLeaves(const Space& s, const std::string& path, std::vector<Leaf>* leaves,
                   int64_t* column) {
  if (s.kind == Space::Kind::kBox || s.kind == Space::Kind::kDiscrete) {
    leaves->push_back(Leaf{path, *column, s.Columns(), s.shape});
    *column += s.Columns();
    return;
  }
  for (const auto& [key, child] : s.children) {
    FlattenLeaves(child, absl::StrCat(path, "/", key), leaves, column);
  }
}

// PointMaze's Dict {achieved_goal [2], desired_goal [2], observation [4]}.
bool IsPointMazeSpace(const Space& s) {
  if (s.kind != Space::Kind::kDict || s.children.size() != 3) return false;
  const Space* achieved = nullptr;
  const Space* desired = nullptr;
  const Space* observation = nullptr;
  for (const auto& [key, child] : s.children) {
    if (key == "achieved_goal") achieved = &child;
    if (key == "desired_goal") desired = &child;
    if (key == "observation") observation = &child;
  }
  return achieved != nullptr && desired != nullptr && observation != nullptr &&
         IsBoxOfShape(*achieved, {2}) && IsBoxOfShape(*desired, {2}) &&
         IsBoxOfShape(*observation, {4});
}

absl::StatusOr<Metadata> ReadMetadata(const std::string& data_dir) {
  const std::string path = (fs::path(data_dir) / kMetadataFile).string();
  const std::string main_path = (fs::path(data_dir) / kMainFile).string();
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    if (HasMinari04Attributes(main_path)) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": missing; ", main_path,
          " keeps its metadata in root attributes, the layout of Minari 0.4.x, which Minari 0.5 "
          "does not load either: load it with minari 0.4 and save it again with minari ≥ 0.5"));
    }
    return absl::InvalidArgumentError(
        absl::StrCat(path,
                     ": missing, expected the dataset's metadata (a Minari 0.5 dataset "
                     "directory holds data/metadata.json and data/main_data.hdf5)"));
  }
  RTDIFF_ASSIGN_OR_RETURN(const std::string text, ReadFileBytes(path));
  Json j = Json::parse(QuoteNonFinite(text), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a JSON object (truncated or corrupt?)"));
  }
  auto missing = [&](const char* key, const char* expected) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": key '", key, "' is missing or not ", expected));
  };
  Metadata m;
  if (!j.contains("minari_version") || !j["minari_version"].is_string()) {
    return missing("minari_version", "a string");
  }
  m.minari_version = j["minari_version"].get<std::string>();
  if (std::find(std::begin(kMinariSupportedVersions), std::end(kMinariSupportedVersions),
                m.minari_version) == std::end(kMinariSupportedVersions)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": key 'minari_version' is '", m.minari_version, "', expected one of ",
        absl::StrJoin(kMinariSupportedVersions, ", "), " (the versions Minari 0.5.3 loads)"));
  }
  if (j.contains("data_format")) {
    if (!j["data_format"].is_string() || j["data_format"].get<std::string>() != "hdf5") {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": key 'data_format' is ", j["data_format"].dump(),
          ", expected \"hdf5\" (rtdiff reads Minari's HDF5 data format, not arrow or parquet)"));
    }
  }
  if (!j.contains("dataset_id") || !j["dataset_id"].is_string()) {
    return missing("dataset_id", "a string");
  }
  m.dataset_id = j["dataset_id"].get<std::string>();
  for (const char* key : {"total_episodes", "total_steps"}) {
    if (!j.contains(key) || !j[key].is_number_integer() || j[key].get<int64_t>() < 0) {
      return missing(key, "a non-negative integer");
    }
  }
  m.total_episodes = j["total_episodes"].get<int64_t>();
  m.total_steps = j["total_steps"].get<int64_t>();
  for (const char* key : {"observation_space", "action_space"}) {
    if (!j.contains(key) || !j[key].is_string()) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": key '", key,
          "' is missing or not a string, expected the serialized space (Minari would rebuild it "
          "from env_spec with gymnasium, which rtdiff does not have)"));
    }
    Json space = Json::parse(QuoteNonFinite(j[key].get<std::string>()), nullptr, false);
    if (space.is_discarded()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": key '", key, "' does not hold a JSON space"));
    }
    RTDIFF_ASSIGN_OR_RETURN(Space parsed, ParseSpace(space, absl::StrCat(path, ": ", key)));
    (std::string(key) == "observation_space" ? m.observation_space : m.action_space) =
        std::move(parsed);
  }
  if (m.action_space.kind != Space::Kind::kBox && m.action_space.kind != Space::Kind::kDiscrete) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": key 'action_space' is a Dict or Tuple, expected a Box or Discrete"));
  }
  if (j.contains("env_spec") && j["env_spec"].is_string()) {
    m.env_spec = j["env_spec"].get<std::string>();
  }
  for (const auto& [key, out] :
       {std::pair{"ref_min_score", &m.ref_min_score}, std::pair{"ref_max_score", &m.ref_max_score},
        std::pair{"rtdiff_behavior_return", &m.rtdiff_behavior_return},
        std::pair{"rtdiff_behavior_normalized_score", &m.rtdiff_behavior_score}}) {
    if (!j.contains(key)) continue;
    const std::optional<double> v = NumberOf(j[key]);
    if (!v.has_value()) return missing(key, "a number");
    *out = *v;
  }
  if (j.contains("rtdiff_env_name")) {
    if (!j["rtdiff_env_name"].is_string()) return missing("rtdiff_env_name", "a string");
    m.has_rtdiff_env_name = true;
    m.rtdiff_env_name = j["rtdiff_env_name"].get<std::string>();
  }
  if (j.contains("rtdiff_level")) {
    if (!j["rtdiff_level"].is_string()) return missing("rtdiff_level", "a string");
    m.rtdiff_level = j["rtdiff_level"].get<std::string>();
  }
  if (j.contains("rtdiff_final_observation")) {
    const Json& v = j["rtdiff_final_observation"];
    if (!v.is_string() || (v != "recorded" && v != "repeated")) {
      return missing("rtdiff_final_observation", "\"recorded\" or \"repeated\"");
    }
    m.final_observation_repeated = v == "repeated";
  }
  return m;
}

}  // namespace rtdiff::minari
