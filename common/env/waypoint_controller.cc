#include "common/env/waypoint_controller.h"

#include <algorithm>
#include <cmath>

namespace rtdiff {
namespace {

constexpr int kNumActions = 5;
// (row, col) deltas in D4RL's action order: NOOP, UP, DOWN, LEFT, RIGHT.
constexpr int kActionDelta[kNumActions][2] = {{0, 0}, {0, -1}, {0, 1}, {-1, 0}, {1, 0}};
constexpr double kSolveThreshold = 0.1;
constexpr double kVelocityThreshold = 0.1;
constexpr double kProportionalGain = 10.0;
constexpr double kDerivativeGain = -1.0;
constexpr double kWaypointJitter = 0.2;
constexpr int kPlanIterations = 50;
constexpr double kPlanDiscount = 0.99;
constexpr int kMaxPlanLength = 100;

// Python's round() on floats: half to even.
int Gridify(double v) { return static_cast<int>(std::nearbyint(v)); }

GridCell MoveOnGrid(const MazeLayout& layout, GridCell from, int action) {
  const GridCell to{from.row + kActionDelta[action][0], from.col + kActionDelta[action][1]};
  if (to.row < 0 || to.row >= layout.rows() || to.col < 0 || to.col >= layout.cols() ||
      layout.IsWall(to)) {
    return from;  // illegal moves act as no-op
  }
  return to;
}

double Distance(const std::array<double, 2>& a, const std::array<double, 2>& b) {
  return std::hypot(a[0] - b[0], a[1] - b[1]);
}

}  // namespace

std::vector<std::array<double, 5>> GridQIteration(const MazeLayout& layout, GridCell target,
                                                  int iterations, double discount) {
  const int n = layout.rows() * layout.cols();
  std::vector<std::array<double, 5>> q(static_cast<size_t>(n), std::array<double, 5>{});
  std::vector<double> value(static_cast<size_t>(n), 0.0);
  for (int it = 0; it < iterations; ++it) {
    for (int s = 0; s < n; ++s) {
      value[s] = *std::max_element(q[s].begin(), q[s].end());
    }
    for (int r = 0; r < layout.rows(); ++r) {
      for (int c = 0; c < layout.cols(); ++c) {
        const int s = r * layout.cols() + c;
        const double reward = (GridCell{r, c} == target) ? 1.0 : 0.0;
        for (int a = 0; a < kNumActions; ++a) {
          const GridCell next = MoveOnGrid(layout, {r, c}, a);
          q[s][a] = reward + discount * value[next.row * layout.cols() + next.col];
        }
      }
    }
  }
  return q;
}

WaypointController::WaypointController(const MazeLayout& layout, uint64_t seed)
    : layout_(layout), rng_(seed) {}

void WaypointController::Plan(const std::array<double, 2>& start, GridCell target) {
  const GridCell start_cell{Gridify(start[0]), Gridify(start[1])};
  const auto q = GridQIteration(layout_, target, kPlanIterations, kPlanDiscount);
  waypoints_.clear();
  GridCell s = start_cell;
  for (int i = 0; i < kMaxPlanLength; ++i) {
    const bool in_grid =
        s.row >= 0 && s.row < layout_.rows() && s.col >= 0 && s.col < layout_.cols();
    int best = 0;
    if (in_grid) {
      const auto& qs = q[s.row * layout_.cols() + s.col];
      best = static_cast<int>(std::max_element(qs.begin(), qs.end()) - qs.begin());
    }
    s = in_grid ? MoveOnGrid(layout_, s, best) : s;
    std::array<double, 2> waypoint{static_cast<double>(s.row), static_cast<double>(s.col)};
    if (s != target) {
      waypoint[0] -= rng_.Uniform() * kWaypointJitter;
      waypoint[1] -= rng_.Uniform() * kWaypointJitter;
    }
    waypoints_.push_back(waypoint);
    if (s == target) break;
  }
  waypoint_index_ = 0;
  previous_position_ = {static_cast<double>(start_cell.row), static_cast<double>(start_cell.col)};
  target_ = {static_cast<double>(target.row), static_cast<double>(target.col)};
  has_plan_ = true;
}

WaypointController::Decision WaypointController::Act(const std::array<double, 2>& position,
                                                     const std::array<double, 2>& velocity,
                                                     const std::array<double, 2>& target) {
  const GridCell target_cell{Gridify(target[0]), Gridify(target[1])};
  const std::array<double, 2> target_coords{static_cast<double>(target_cell.row),
                                            static_cast<double>(target_cell.col)};
  if (!has_plan_ || Distance(target_, target_coords) > 1e-3) Plan(position, target_cell);

  const double dist_to_target = Distance(position, target_);
  const double moved = Distance(previous_position_, position);
  const bool not_solved = dist_to_target >= kSolveThreshold || moved >= kVelocityThreshold;
  const std::array<double, 2> waypoint = not_solved ? waypoints_[waypoint_index_] : target_;

  Decision decision;
  for (int i = 0; i < 2; ++i) {
    decision.action[i] = std::clamp(
        kProportionalGain * (waypoint[i] - position[i]) + kDerivativeGain * velocity[i], -1.0, 1.0);
  }
  if (not_solved && Distance(position, waypoint) < kSolveThreshold && moved < kVelocityThreshold &&
      waypoint_index_ + 1 < waypoints_.size()) {
    ++waypoint_index_;
  }
  previous_position_ = position;
  decision.solved = !not_solved;
  return decision;
}

}  // namespace rtdiff
