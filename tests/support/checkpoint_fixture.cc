#include "tests/support/checkpoint_fixture.h"

#include <filesystem>
#include <memory>
#include <vector>

#include "common/base/rng.h"
#include "common/base/sha256.h"
#include "common/checkpoint/checkpoint.h"

namespace rtdiff {
namespace testing {

absl::StatusOr<std::string> MakeTinyCheckpoint(const std::string& dir,
                                               const TinyCheckpointOptions& o) {
  ModelSpec spec;
  spec.env_name = o.env_name;
  spec.layout = {o.direction, o.obs_dim, o.action_dim,
                 o.direction == Direction::kTransition ? 0 : o.horizon};
  spec.net.width = 16;
  spec.net.depth = 1;
  spec.edm.sampling_steps = o.sampling_steps;
  NormalizerStats stats;
  for (int64_t i = 0; i < o.obs_dim; ++i) {
    stats.obs_mean.push_back(i < 2 ? 1.5f + 0.5f * static_cast<float>(i) : 0.0f);
    stats.obs_std.push_back(0.7f + 0.2f * static_cast<float>(i));
    stats.delta_mean.push_back(0.0f);
    stats.delta_std.push_back(i < 2 ? 0.03f : 0.2f);
  }
  stats.action_mean.assign(o.action_dim, 0.0f);
  stats.action_std.assign(o.action_dim, 0.6f);
  stats.reward_std = 0.5f;
  stats.terminal_std = 0.2f;
  absl::StatusOr<std::unique_ptr<DiffusionModel>> model =
      DiffusionModel::Create(spec, stats, o.seed);
  if (!model.ok()) return model.status();

  StatePool pool;
  pool.states = FloatMatrix(20, o.obs_dim);
  Rng rng(o.seed + 7);
  for (float& v : pool.states.data) v = static_cast<float>(rng.Normal());
  pool.terminal.assign(20, 0);
  pool.terminal[3] = 1;
  TrainSummary summary;
  summary.steps_requested = summary.steps_done = 1;
  summary.batch = 4;
  summary.lr = 3e-4;
  summary.loss_log = {{1, 1.0, 3e-4}};
  std::vector<CheckpointExtraFile> extras;
  if (o.with_ood_file) extras.push_back({kOodDetectorFile, "not a real detector"});
  if (absl::Status saved = SaveCheckpoint(dir, **model, summary, pool, /*overwrite=*/false, extras);
      !saved.ok()) {
    return saved;
  }
  return Sha256OfFile((std::filesystem::path(dir) / kManifestFile).string());
}

}  // namespace testing
}  // namespace rtdiff
