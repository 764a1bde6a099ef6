#include "common/data/synthetic_file.h"

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/data/d4rl_hdf5.h"

namespace rtdiff {
namespace {

using Type = AuxiliaryArray::Type;
constexpr const char* kIntKeys[] = {"job",         "seed",   "state_index",
                                    "noise_index", "length", "first_transition"};

}  // namespace

absl::Status WriteSyntheticFile(const std::string& path, const std::string& env_name,
                                const TransitionBatch& batch) {
  Dataset d = batch.ToDataset();
  d.env_name = env_name;
  std::vector<AuxiliaryArray> arrays;
  for (const char* key : kIntKeys)
    arrays.push_back({absl::StrCat("trajectories/", key), Type::kInt64, {}, {}});
  arrays.push_back({"trajectories/cut_distance", Type::kFloat32, {}, {}});
  for (const TrajectoryRecord& t : batch.trajectories) {
    arrays[0].ints.push_back(t.job);
    arrays[1].ints.push_back(static_cast<int64_t>(t.job_seed));
    arrays[2].ints.push_back(t.state_index);
    arrays[3].ints.push_back(t.noise_index);
    arrays[4].ints.push_back(t.length);
    arrays[5].ints.push_back(t.first_transition);
    arrays[6].floats.push_back(t.cut_distance);
  }
  return WriteD4rlFile(path, d, arrays);
}

absl::StatusOr<TransitionBatch> ReadSyntheticFile(const std::string& path, std::string* env_name) {
  RTDIFF_ASSIGN_OR_RETURN(Dataset d, ReadD4rlFile(path));
  if (d.next_observations.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": key 'next_observations' is missing; a synthetic file has it"));
  }
  if (env_name != nullptr) *env_name = d.env_name;
  std::vector<AuxiliaryArray> arrays;
  for (const char* key : kIntKeys) {
    RTDIFF_ASSIGN_OR_RETURN(
        AuxiliaryArray a,
        ReadAuxiliaryArray(path, absl::StrCat("trajectories/", key), Type::kInt64));
    arrays.push_back(std::move(a));
  }
  RTDIFF_ASSIGN_OR_RETURN(AuxiliaryArray cut,
                          ReadAuxiliaryArray(path, "trajectories/cut_distance", Type::kFloat32));
  const size_t count = arrays[0].ints.size();
  for (const AuxiliaryArray& a : arrays) {
    if (a.ints.size() != count) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": key '", a.key, "' has ", a.ints.size(), " rows, expected ", count));
    }
  }
  if (cut.floats.size() != count) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": key 'trajectories/cut_distance' has ",
                                                   cut.floats.size(), " rows, expected ", count));
  }
  TransitionBatch batch;
  batch.observations = std::move(d.observations);
  batch.actions = std::move(d.actions);
  batch.next_observations = std::move(d.next_observations);
  batch.rewards = std::move(d.rewards);
  batch.terminals = std::move(d.terminals);
  batch.timeouts = std::move(d.timeouts);
  int64_t expected_first = 0;
  for (size_t i = 0; i < count; ++i) {
    TrajectoryRecord t;
    t.job = arrays[0].ints[i];
    t.job_seed = static_cast<uint64_t>(arrays[1].ints[i]);
    t.state_index = arrays[2].ints[i];
    t.noise_index = arrays[3].ints[i];
    t.length = arrays[4].ints[i];
    t.first_transition = arrays[5].ints[i];
    t.cut_distance = cut.floats[i];
    if (t.length < 0 || t.first_transition != expected_first) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": trajectory ", i, " has length ", t.length, " and first_transition ",
          t.first_transition, ", expected a length >= 0 starting at ", expected_first));
    }
    expected_first += t.length;
    batch.trajectories.push_back(t);
  }
  if (expected_first != batch.size()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": trajectories/length sums to ",
                                                   expected_first, ", but the file has ",
                                                   batch.size(), " transitions"));
  }
  return batch;
}

}  // namespace rtdiff
