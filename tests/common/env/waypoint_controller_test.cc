#include "common/env/waypoint_controller.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/env/env_registry.h"
#include "common/env/maze2d_env.h"

namespace rtdiff {
namespace {

class WaypointControllerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spec_ = *FindEnvSpec("maze2d-umaze");
    env_ = std::move(Maze2dEnv::Create(spec_)).value();
  }
  EnvSpec spec_;
  std::unique_ptr<Maze2dEnv> env_;
};

// After 50 hard-max backups, a cell d moves from the target is worth sum_{k=d}^{49} 0.99^k.
TEST_F(WaypointControllerTest, QIterationValuesDecayWithGridDistanceToTarget) {
  const MazeLayout& layout = env_->layout();
  const auto q = GridQIteration(layout, {1, 1}, 50, 0.99);
  auto value = [&](int r, int c) {
    const auto& qs = q[r * layout.cols() + c];
    return *std::max_element(qs.begin(), qs.end());
  };
  // The U: (1,1) ← (1,2) ← (1,3) ← (2,3) ← (3,3) ← (3,2) ← (3,1).
  const GridCell path[] = {{1, 1}, {1, 2}, {1, 3}, {2, 3}, {3, 3}, {3, 2}, {3, 1}};
  for (int d = 0; d < 7; ++d) {
    double expected = 0.0;
    for (int k = d; k < 50; ++k) expected += std::pow(0.99, k);
    EXPECT_NEAR(value(path[d].row, path[d].col), expected, 1e-9) << "distance " << d;
  }
}

TEST_F(WaypointControllerTest, PlansTheCellPathWithJitteredWaypoints) {
  WaypointController controller(env_->layout(), 1);
  controller.Act({3.0, 1.0}, {0.0, 0.0}, {1.05, 0.97});
  const auto& w = controller.waypoints();
  const GridCell expected[] = {{3, 2}, {3, 3}, {2, 3}, {1, 3}, {1, 2}, {1, 1}};
  ASSERT_EQ(w.size(), 6u);
  for (size_t i = 0; i < w.size(); ++i) {
    const double dr = expected[i].row - w[i][0], dc = expected[i].col - w[i][1];
    if (i + 1 == w.size()) {
      EXPECT_EQ(dr, 0.0);  // the target itself is not jittered
      EXPECT_EQ(dc, 0.0);
    } else {
      EXPECT_GE(dr, 0.0);
      EXPECT_LT(dr, 0.2);
      EXPECT_GE(dc, 0.0);
      EXPECT_LT(dc, 0.2);
    }
  }
}

// From every free cell of umaze (D4RL's reset distribution, at its extremes), the controller
// brings the ball to the goal within the episode limit.
TEST_F(WaypointControllerTest, ReachesTheGoalFromEveryFreeCellOfUmaze) {
  for (const GridCell& start : env_->layout().FreeAndGoalCells()) {
    for (const auto& offset :
         {std::array{0.0, 0.0}, std::array{0.1, -0.1}, std::array{-0.1, 0.1}}) {
      WaypointController controller(env_->layout(), 11);
      env_->SetState({start.row + offset[0], start.col + offset[1], 0.0, 0.0});
      Observation obs = env_->GetObservation();
      int solved_at = -1;
      for (int t = 0; t < spec_.max_episode_steps; ++t) {
        const auto decision = controller.Act({obs[0], obs[1]}, {obs[2], obs[3]}, env_->target());
        if (decision.solved) {
          solved_at = t;
          break;
        }
        obs = env_->Step(decision.action).obs;
      }
      ASSERT_GE(solved_at, 0) << "from cell (" << start.row << ", " << start.col << ")";
      EXPECT_LT(std::hypot(obs[0] - 1.0, obs[1] - 1.0), 0.1);
    }
  }
}

}  // namespace
}  // namespace rtdiff
