#include "common/env/maze_layout.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace rtdiff {

absl::StatusOr<MazeLayout> MazeLayout::Parse(std::string_view spec) {
  if (!spec.empty() && spec.back() == '\\') spec.remove_suffix(1);
  if (spec.empty()) return absl::InvalidArgumentError("maze layout: empty layout string");
  const std::vector<absl::string_view> lines =
      absl::StrSplit(absl::string_view(spec.data(), spec.size()), '\\');
  MazeLayout layout;
  layout.rows_ = static_cast<int>(lines.size());
  layout.cols_ = static_cast<int>(lines[0].size());
  if (layout.cols_ == 0) return absl::InvalidArgumentError("maze layout: row 0 is empty");
  std::vector<GridCell> free_cells;
  int goals = 0;
  for (int r = 0; r < layout.rows_; ++r) {
    if (static_cast<int>(lines[r].size()) != layout.cols_) {
      return absl::InvalidArgumentError(absl::StrCat("maze layout: row ", r, " has ",
                                                     lines[r].size(), " cells, expected ",
                                                     layout.cols_, " (the length of row 0)"));
    }
    for (int c = 0; c < layout.cols_; ++c) {
      const char tile = lines[r][c];
      switch (tile) {
        case '#':
          layout.cells_.push_back(MazeCell::kWall);
          break;
        case 'O':
        case ' ':
        case '0':
          layout.cells_.push_back(MazeCell::kFree);
          free_cells.push_back({r, c});
          break;
        case 'G':
          layout.cells_.push_back(MazeCell::kGoal);
          layout.goal_ = {r, c};
          ++goals;
          break;
        default:
          return absl::InvalidArgumentError(
              absl::StrCat("maze layout: unknown tile '", std::string(1, tile), "' at row ", r,
                           ", column ", c, "; expected '#', 'O' or 'G'"));
      }
    }
  }
  if (goals > 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("maze layout: ", goals, " goal cells ('G'), expected at most one"));
  }
  if (free_cells.empty()) {
    return absl::InvalidArgumentError("maze layout: no free cell ('O'), expected at least one");
  }
  std::sort(free_cells.begin(), free_cells.end());
  layout.has_goal_ = goals == 1;
  if (!layout.has_goal_) layout.goal_ = free_cells.front();
  layout.free_and_goal_ = free_cells;
  if (layout.has_goal_) layout.free_and_goal_.push_back(layout.goal_);
  return layout;
}

MazeCell MazeLayout::cell(int row, int col) const {
  if (row < 0 || row >= rows_ || col < 0 || col >= cols_) return MazeCell::kWall;
  return cells_[static_cast<size_t>(row * cols_ + col)];
}

std::vector<GridCell> MazeLayout::WallCellsBorderingFreeSpace() const {
  std::vector<GridCell> out;
  for (int r = 0; r < rows_; ++r) {
    for (int c = 0; c < cols_; ++c) {
      if (!IsWall(r, c)) continue;
      if (!IsWall(r - 1, c) || !IsWall(r + 1, c) || !IsWall(r, c - 1) || !IsWall(r, c + 1)) {
        out.push_back({r, c});
      }
    }
  }
  return out;
}

GridCell MazeLayout::CellAtPosition(double x, double y) const {
  // Cell r spans world [r + 0.5, r + 1.5) = observation [r - 0.7, r + 0.3).
  const double offset = kBodyOffset - 1.0 + kWallHalfSize;
  return {static_cast<int>(std::floor(x + offset)), static_cast<int>(std::floor(y + offset))};
}

bool MazeLayout::PositionInWall(double x, double y) const { return IsWall(CellAtPosition(x, y)); }

double MazeLayout::DepthInsideWall(double x, double y) const {
  const GridCell c = CellAtPosition(x, y);
  if (!IsWall(c)) return 0.0;
  // Box centre in observation coordinates.
  const double cx = c.row + 1.0 - kBodyOffset;
  const double cy = c.col + 1.0 - kBodyOffset;
  return std::min(kWallHalfSize - std::abs(x - cx), kWallHalfSize - std::abs(y - cy));
}

double MazeLayout::DistanceToWall(double x, double y) const {
  const GridCell at = CellAtPosition(x, y);
  if (IsWall(at)) return 0.0;
  // Cells are 1 × 1, so the nearest wall within reach of the ball is a neighbour; beyond them the
  // distance is at least 1.
  double nearest = 1.0;
  for (int dr = -1; dr <= 1; ++dr) {
    for (int dc = -1; dc <= 1; ++dc) {
      if (!IsWall(at.row + dr, at.col + dc)) continue;
      const double cx = at.row + dr + 1.0 - kBodyOffset;
      const double cy = at.col + dc + 1.0 - kBodyOffset;
      const double gx = std::max(std::abs(x - cx) - kWallHalfSize, 0.0);
      const double gy = std::max(std::abs(y - cy) - kWallHalfSize, 0.0);
      nearest = std::min(nearest, std::hypot(gx, gy));
    }
  }
  return nearest;
}

std::string MazeLayout::ToString() const {
  std::string out;
  for (int r = 0; r < rows_; ++r) {
    if (r > 0) out += '\\';
    for (int c = 0; c < cols_; ++c) out += static_cast<char>(cell(r, c));
  }
  return out;
}

}  // namespace rtdiff
