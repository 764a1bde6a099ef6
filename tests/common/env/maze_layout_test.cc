#include "common/env/maze_layout.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/env/env_registry.h"

namespace rtdiff {
namespace {

struct LayoutCase {
  const char* env;
  int rows, cols, free_and_goal;
  GridCell goal;
};

class MazeLayoutTest : public ::testing::TestWithParam<LayoutCase> {};

TEST_P(MazeLayoutTest, ParsesD4rlLayoutWithItsGoalCell) {
  const LayoutCase& c = GetParam();
  absl::StatusOr<EnvSpec> spec = FindEnvSpec(c.env);
  ASSERT_TRUE(spec.ok()) << spec.status();
  absl::StatusOr<MazeLayout> layout = MazeLayout::Parse(spec->layout);
  ASSERT_TRUE(layout.ok()) << layout.status();
  EXPECT_EQ(layout->rows(), c.rows);
  EXPECT_EQ(layout->cols(), c.cols);
  EXPECT_EQ(static_cast<int>(layout->FreeAndGoalCells().size()), c.free_and_goal);
  EXPECT_TRUE(layout->has_goal());
  EXPECT_EQ(layout->goal(), c.goal);
  EXPECT_EQ(layout->cell(c.goal.row, c.goal.col), MazeCell::kGoal);
  // D4RL order: free cells sorted, then the goal last.
  EXPECT_EQ(layout->FreeAndGoalCells().back(), c.goal);
  EXPECT_EQ(layout->ToString(), spec->layout);
}

INSTANTIATE_TEST_SUITE_P(AllMazes, MazeLayoutTest,
                         ::testing::Values(LayoutCase{"maze2d-umaze", 5, 5, 7, {1, 1}},
                                           LayoutCase{"maze2d-medium", 8, 8, 26, {6, 6}},
                                           LayoutCase{"maze2d-large", 9, 12, 46, {7, 9}}),
                         [](const auto& param_info) {
                           std::string name = param_info.param.env;
                           for (char& ch : name) ch = ch == '-' ? '_' : ch;
                           return name;
                         });

TEST(MazeLayoutParseTest, RejectsBadLayoutsNamingThePlace) {
  struct Bad {
    const char* spec;
    const char* message_part;
  } cases[] = {
      {"", "empty"},
      {"###\\#O\\###", "row 1 has 2 cells, expected 3"},
      {"###\\#X#\\###", "unknown tile 'X' at row 1, column 1"},
      {"####\\#GG#\\####", "2 goal cells"},
      {"###\\###", "no free cell"},
  };
  for (const Bad& b : cases) {
    absl::StatusOr<MazeLayout> layout = MazeLayout::Parse(b.spec);
    ASSERT_FALSE(layout.ok()) << b.spec;
    EXPECT_EQ(layout.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(layout.status().message().find(b.message_part), std::string::npos)
        << layout.status().message();
  }
}

TEST(MazeLayoutGeometryTest, MapsObservationPositionsToCellsWithD4rlOffset) {
  absl::StatusOr<MazeLayout> layout = MazeLayout::Parse("#####\\#GOO#\\###O#\\#OOO#\\#####");
  ASSERT_TRUE(layout.ok());
  // Cell (r, c) covers x in [r - 0.7, r + 0.3).
  EXPECT_EQ(layout->CellAtPosition(1.0, 1.0), (GridCell{1, 1}));
  EXPECT_EQ(layout->CellAtPosition(0.29, 1.0), (GridCell{0, 1}));
  EXPECT_EQ(layout->CellAtPosition(0.31, 1.0), (GridCell{1, 1}));
  EXPECT_EQ(layout->CellAtPosition(1.29, 1.0), (GridCell{1, 1}));
  EXPECT_EQ(layout->CellAtPosition(1.31, 1.0), (GridCell{2, 1}));
  EXPECT_FALSE(layout->PositionInWall(1.0, 1.0));
  EXPECT_TRUE(layout->PositionInWall(2.0, 1.0));  // cell (2, 1) is a wall
  // Centre of wall cell (2, 1) is observation (1.8, 0.8): 0.5 from each face.
  EXPECT_NEAR(layout->DepthInsideWall(1.8, 0.8), 0.5, 1e-12);
  EXPECT_NEAR(layout->DepthInsideWall(1.4, 0.8), 0.1, 1e-12);
  EXPECT_EQ(layout->DepthInsideWall(1.0, 1.0), 0.0);
  // Distance to the nearest wall box: cell (2, 1)'s box spans x in [1.3, 2.3]; cell (1, 0)'s
  // spans y in [-0.7, 0.3]; cell (0, 1)'s spans x in [-0.7, 0.3].
  EXPECT_NEAR(layout->DistanceToWall(1.2, 1.0), 0.1, 1e-12);     // below wall (2, 1)
  EXPECT_NEAR(layout->DistanceToWall(0.8, 0.6), 0.3, 1e-12);     // beside wall (1, 0)
  EXPECT_NEAR(layout->DistanceToWall(1.0, 1.0), 0.3, 1e-12);     // the goal, 0.3 above (2, 1)
  EXPECT_NEAR(layout->DistanceToWall(1.0, 2.0), 0.3, 1e-12);     // cell (1, 2): wall (2, 2) below
  EXPECT_EQ(layout->DistanceToWall(1.8, 0.8), 0.0);              // inside a wall
  EXPECT_NEAR(layout->DistanceToWall(2.25, 2.35), 0.05, 1e-12);  // free cell (2, 3), by (2, 2)
}

TEST(MazeLayoutGeometryTest, FindsWallsBorderingFreeSpace) {
  absl::StatusOr<MazeLayout> layout = MazeLayout::Parse("#####\\#GOO#\\###O#\\#OOO#\\#####");
  ASSERT_TRUE(layout.ok());
  const auto walls = layout->WallCellsBorderingFreeSpace();
  // 18 walls; only the four corners and (2, 0) touch nothing but walls.
  EXPECT_EQ(walls.size(), 13u);
  for (const GridCell& w : walls) EXPECT_TRUE(layout->IsWall(w));
}

}  // namespace
}  // namespace rtdiff
