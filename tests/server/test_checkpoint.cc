#include "tests/server/test_checkpoint.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>

#include "common/base/rng.h"
#include "common/checkpoint/checkpoint.h"
#include "common/synthesis/synthesizer.h"

namespace rtdiff::server::testing {

void WriteTestCheckpoint(const std::string& dir, const TestCheckpointOptions& o) {
  ModelSpec spec;
  spec.env_name = "test-env";
  spec.layout = {o.direction, o.obs_dim, o.action_dim,
                 o.direction == Direction::kTransition ? 0 : o.horizon};
  spec.net.width = 16;
  spec.net.depth = 1;
  NormalizerStats stats;
  stats.obs_mean.assign(o.obs_dim, 0.5f);
  stats.obs_std.assign(o.obs_dim, 2.0f);
  stats.action_mean.assign(o.action_dim, 0.0f);
  stats.action_std.assign(o.action_dim, 1.0f);
  stats.delta_mean.assign(o.obs_dim, 0.0f);
  stats.delta_std.assign(o.obs_dim, 0.1f);
  stats.reward_std = 1.0f;
  stats.terminal_std = 0.5f;
  auto model = DiffusionModel::Create(spec, stats, o.seed);
  ASSERT_TRUE(model.ok()) << model.status();
  StatePool pool;
  pool.states = FloatMatrix(20, o.obs_dim);
  Rng rng(o.seed + 7);
  for (float& v : pool.states.data) v = static_cast<float>(rng.Normal());
  pool.terminal.assign(20, 0);
  pool.terminal[3] = 1;
  std::vector<CheckpointExtraFile> extras;
  if (o.with_ood_file) extras.push_back({kOodDetectorFile, "not a real detector"});
  const absl::Status saved = SaveCheckpoint(dir, **model, TrainSummary{}, pool, false, extras);
  ASSERT_TRUE(saved.ok()) << saved;
}

std::string MakeTempDir(const std::string& tag) {
  static std::atomic<int> counter{0};
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) /
      ("rtdiff_server_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace rtdiff::server::testing
