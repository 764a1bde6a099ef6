#include "common/analysis/simulator_correction.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/env/env_reward.h"
#include "common/env/maze2d_env.h"

namespace rtdiff {

absl::Status CorrectWithSimulator(const EnvSpec& env, TransitionBatch* batch) {
  if (batch->observations.cols != 4 || batch->actions.cols != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("the synthetic transitions have obs_dim ", batch->observations.cols,
                     " and action_dim ", batch->actions.cols, "; ", env.name, " has 4 and 2"));
  }
  for (float v : batch->observations.data) {
    if (!std::isfinite(v))
      return absl::InvalidArgumentError("observations hold a non-finite value");
  }
  RTDIFF_ASSIGN_OR_RETURN(const EnvReward reward, EnvReward::ForEnv(env.name));
  absl::StatusOr<std::unique_ptr<Maze2dEnv>> sim = Maze2dEnv::Create(env);
  if (!sim.ok()) {
    return absl::InternalError(
        absl::StrCat("cannot build the ", env.name, " simulator: ", sim.status().message()));
  }
  for (int64_t r = 0; r < batch->size(); ++r) {
    const float* s = batch->observations.row(r);
    const float* a = batch->actions.row(r);
    (*sim)->SetState({s[0], s[1], s[2], s[3]});
    const StepResult step = (*sim)->Step({a[0], a[1]});
    float* next = batch->next_observations.row(r);
    for (int k = 0; k < 4; ++k) next[k] = static_cast<float>(step.obs[k]);
    batch->rewards[r] = static_cast<float>(reward(s));
  }
  return absl::OkStatus();
}

}  // namespace rtdiff
