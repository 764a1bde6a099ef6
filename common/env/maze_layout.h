// MazeLayout: a Maze2D grid parsed from a D4RL layout string, plus the geometry that maps grid
// cells to MuJoCo world coordinates and to observation (qpos) coordinates.
//
// Layout strings list rows separated by '\' with '#' = wall, 'O' (or ' ' / '0') = free and
// 'G' = goal, e.g. "#####\#GOO#\###O#\#OOO#\#####". Cell (row, col) indexes the string.
//
// Geometry (D4RL pointmaze): the wall box of cell (r, c) is centred at world (r + 1, c + 1) with
// half-size 0.5; the ball's body sits at world (1.2, 1.2), so an observation position (x, y) =
// qpos is at world (x + 1.2, y + 1.2). Hence cell (r, c) covers observation positions
// x ∈ [r - 0.7, r + 0.3), y ∈ [c - 0.7, c + 0.3), and "the goal cell exactly" is qpos (r, c).
//
// Thread-safety: immutable after Parse; safe to share.
#ifndef RTDIFF_COMMON_ENV_MAZE_LAYOUT_H_
#define RTDIFF_COMMON_ENV_MAZE_LAYOUT_H_

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace rtdiff {

enum class MazeCell : char { kWall = '#', kFree = 'O', kGoal = 'G' };

struct GridCell {
  int row = 0;
  int col = 0;
  bool operator==(const GridCell& o) const { return row == o.row && col == o.col; }
  bool operator!=(const GridCell& o) const { return !(*this == o); }
  bool operator<(const GridCell& o) const { return row != o.row ? row < o.row : col < o.col; }
};

class MazeLayout {
 public:
  // World offset of the ball's body: world = observation position + kBodyOffset.
  static constexpr double kBodyOffset = 1.2;
  // Half-size of a wall box in x and y.
  static constexpr double kWallHalfSize = 0.5;

  // Parses a layout string. Fails with INVALID_ARGUMENT (naming the row and column) on an empty
  // layout, rows of unequal length, an unknown tile, more than one goal or no free cell.
  [[nodiscard]] static absl::StatusOr<MazeLayout> Parse(std::string_view spec);

  int rows() const { return rows_; }
  int cols() const { return cols_; }
  // Cells outside the grid count as walls.
  MazeCell cell(int row, int col) const;
  bool IsWall(int row, int col) const { return cell(row, col) == MazeCell::kWall; }
  bool IsWall(const GridCell& c) const { return IsWall(c.row, c.col); }

  // Free ('O') cells sorted by (row, col), then the goal cell if any: D4RL's
  // `empty_and_goal_locations`, the set resets and random goals are drawn from.
  const std::vector<GridCell>& FreeAndGoalCells() const { return free_and_goal_; }
  // Wall cells with at least one 4-neighbour that is not a wall.
  std::vector<GridCell> WallCellsBorderingFreeSpace() const;
  bool has_goal() const { return has_goal_; }
  // The 'G' cell; when the layout has none, the first free cell (as D4RL does).
  GridCell goal() const { return goal_; }

  // The grid cell whose area contains observation position (x, y) (see geometry above).
  GridCell CellAtPosition(double x, double y) const;
  // True when observation position (x, y) lies inside a wall cell's box.
  bool PositionInWall(double x, double y) const;
  // Distance from observation position (x, y) into the wall box that contains it (0 when the
  // position is in free space): how far it has penetrated from the nearest box face.
  double DepthInsideWall(double x, double y) const;
  // Euclidean distance from observation position (x, y) to the nearest wall box (0 inside one).
  // The ball (radius 0.1) touches a wall when this is < 0.1.
  double DistanceToWall(double x, double y) const;

  // The layout string in D4RL form (rows joined by '\').
  std::string ToString() const;

 private:
  MazeLayout() = default;

  int rows_ = 0;
  int cols_ = 0;
  std::vector<MazeCell> cells_;  // row-major
  std::vector<GridCell> free_and_goal_;
  bool has_goal_ = false;
  GridCell goal_;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_MAZE_LAYOUT_H_
