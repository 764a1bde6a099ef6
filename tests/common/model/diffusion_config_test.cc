#include "common/model/diffusion_config.h"

#include <gtest/gtest.h>

namespace rtdiff {
namespace {

TEST(DiffusionConfigTest, DefaultTimeDimNeverNarrowsTheInput) {
  // SynthER's 128 where the input fits: a Maze2D transition row (2·4 + 2 + 2 = 12) and a
  // horizon-3 window (4·7 + 4 = 32).
  EXPECT_EQ(DefaultTimeDim({Direction::kTransition, 4, 2, 0}), 128);
  EXPECT_EQ(DefaultTimeDim({Direction::kForward, 4, 2, 3}), 128);
  // A horizon-32 window: 33·7 + 4 = 235 inputs → 256.
  EXPECT_EQ(DefaultTimeDim({Direction::kReverse, 4, 2, 32}), 256);
  // Transition rows of 2·ds + da + 2 inputs: exactly 128 stay at 128, 129 go to 256.
  EXPECT_EQ(DefaultTimeDim({Direction::kTransition, 50, 26, 0}), 128);
  EXPECT_EQ(DefaultTimeDim({Direction::kTransition, 50, 27, 0}), 256);
  // Never past ValidateModelSpec's bound, so the default always validates.
  ModelSpec spec;
  spec.layout = {Direction::kReverse, 4, 2, 4095};
  spec.net.time_dim = DefaultTimeDim(spec.layout);
  EXPECT_EQ(spec.net.time_dim, 4096);
  EXPECT_TRUE(ValidateModelSpec(spec).ok()) << ValidateModelSpec(spec);
}

TEST(DiffusionConfigTest, ValidateModelSpecNamesTheBadField) {
  ModelSpec spec;
  spec.layout = {Direction::kReverse, 4, 2, 32};
  ASSERT_TRUE(ValidateModelSpec(spec).ok());
  spec.net.time_dim = 0;
  EXPECT_EQ(ValidateModelSpec(spec).message(), "time_dim must be >= 1, got 0");
  spec.net.time_dim = 4097;
  EXPECT_EQ(ValidateModelSpec(spec).message(), "time_dim must be <= 4096, got 4097");
}

}  // namespace
}  // namespace rtdiff
