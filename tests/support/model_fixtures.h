// Small, valid model inputs shared by the tests that build a DiffusionModel without training one.
#ifndef RTDIFF_TESTS_SUPPORT_MODEL_FIXTURES_H_
#define RTDIFF_TESTS_SUPPORT_MODEL_FIXTURES_H_

#include "common/model/normalizer.h"

namespace rtdiff {
namespace testing {

// Normaliser statistics for a Maze2D-shaped model (obs_dim 4, action_dim 2), every field set
// (none at its default), so a round trip that drops one is seen.
NormalizerStats Maze2dNormalizerStats();

}  // namespace testing
}  // namespace rtdiff

#endif  // RTDIFF_TESTS_SUPPORT_MODEL_FIXTURES_H_
