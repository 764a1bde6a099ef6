#include "common/env/env_registry.h"

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rtdiff {
namespace {

constexpr char kUmaze[] = "#####\\#GOO#\\###O#\\#OOO#\\#####";
constexpr char kMedium[] =
    "########\\#OO##OO#\\#OO#OOO#\\##OOO###\\#OO#OOO#\\#O#OO#O#\\#OOO#OG#\\########";
constexpr char kLarge[] =
    "############\\#OOOO#OOOOO#\\#O##O#O#O#O#\\#OOOOOO#OOO#\\#O####O###O#\\#OO#O#OOOOO#\\"
    "##O#O#O#O###\\#OO#OOO#OGO#\\############";

// Reference returns from D4RL's registration of the -v1 environments.
const std::vector<EnvSpec>& Registry() {
  static const auto* registry = new std::vector<EnvSpec>{
      {"maze2d-umaze", kUmaze, RewardType::kSparse, 300, 23.85, 161.86, 1000000},
      {"maze2d-medium", kMedium, RewardType::kSparse, 600, 13.13, 277.39, 2000000},
      {"maze2d-large", kLarge, RewardType::kSparse, 800, 6.7, 273.99, 4000000},
      {"maze2d-umaze-dense", kUmaze, RewardType::kDense, 300, 68.537689, 193.66285642381482,
       1000000},
      {"maze2d-medium-dense", kMedium, RewardType::kDense, 600, 44.264742, 297.4552547777125,
       2000000},
      {"maze2d-large-dense", kLarge, RewardType::kDense, 800, 30.569041, 303.4857382709002,
       4000000},
  };
  return *registry;
}

}  // namespace

absl::StatusOr<EnvSpec> FindEnvSpec(const std::string& name) {
  std::string base = name;
  if (absl::EndsWith(base, "-v1")) base.resize(base.size() - 3);
  for (const EnvSpec& spec : Registry()) {
    if (spec.name == base) return spec;
  }
  return absl::NotFoundError(
      absl::StrCat("unknown env '", name, "'; valid names: ", absl::StrJoin(EnvNames(), ", ")));
}

std::vector<std::string> EnvNames() {
  std::vector<std::string> names;
  for (const EnvSpec& spec : Registry()) names.push_back(spec.name);
  return names;
}

double NormalizedScore(const EnvSpec& spec, double episode_return) {
  return 100.0 * (episode_return - spec.ref_min_score) / (spec.ref_max_score - spec.ref_min_score);
}

}  // namespace rtdiff
