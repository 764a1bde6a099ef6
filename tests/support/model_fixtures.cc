#include "tests/support/model_fixtures.h"

namespace rtdiff {
namespace testing {

NormalizerStats Maze2dNormalizerStats() {
  NormalizerStats s;
  s.obs_mean = {1.5f, 2.25f, 0.01f, -0.02f};
  s.obs_std = {0.7f, 0.9f, 1.3f, 1.1f};
  s.action_mean = {0.05f, -0.1f};
  s.action_std = {0.6f, 0.55f};
  s.reward_mean = 0.3f;
  s.reward_std = 0.45f;
  s.terminal_mean = 0.05f;
  s.terminal_std = 0.2179f;
  s.delta_mean = {0.001f, -0.002f, 0.0f, 0.01f};
  s.delta_std = {0.03f, 0.031f, 0.2f, 0.21f};
  return s;
}

}  // namespace testing
}  // namespace rtdiff
