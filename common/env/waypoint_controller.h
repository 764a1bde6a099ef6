// WaypointController: D4RL's Maze2D expert (pointmaze/waypoint_controller.py), the policy that
// generates the datasets and defines the reference maximum score.
//
// Planning: hard-max Q-iteration on the grid (5 actions: no-op, up, down, left, right — D4RL's
// order, which also breaks ties — deterministic moves, walls block, 50 iterations, discount
// 0.99, reward 1 in the target cell), then a greedy rollout gives the cell path. Every waypoint
// but the target is shifted by −U(0, 0.2) per coordinate. Control: a = clip(10·(w − pos) − vel, ±1)
// toward the current waypoint w; the next waypoint is taken when within 0.1 of w and the position
// moved < 0.1 since the previous call. The task counts as solved at the target cell (same test).
//
// A new plan is made when the target's grid cell changes or after Replan().
//
// Thread-safety: mutable state; one controller per rollout.
#ifndef RTDIFF_COMMON_ENV_WAYPOINT_CONTROLLER_H_
#define RTDIFF_COMMON_ENV_WAYPOINT_CONTROLLER_H_

#include <array>
#include <vector>

#include "common/base/rng.h"
#include "common/env/maze_layout.h"

namespace rtdiff {

// Hard-max Q-iteration on the grid; returns Q[cell_index][action], cell_index = row * cols + col.
// Exposed for tests.
std::vector<std::array<double, 5>> GridQIteration(const MazeLayout& layout, GridCell target,
                                                  int iterations, double discount);

class WaypointController {
 public:
  struct Decision {
    std::array<double, 2> action{};
    bool solved = false;  // at the target cell and nearly still
  };

  // `layout` must outlive the controller. `seed` drives the waypoint jitter.
  WaypointController(const MazeLayout& layout, uint64_t seed);

  Decision Act(const std::array<double, 2>& position, const std::array<double, 2>& velocity,
               const std::array<double, 2>& target);

  // Forces a fresh plan from the next Act() call's position (a new episode).
  void Replan() { has_plan_ = false; }

  // The current plan (waypoints in observation coordinates), for tests and plots.
  const std::vector<std::array<double, 2>>& waypoints() const { return waypoints_; }

 private:
  void Plan(const std::array<double, 2>& start, GridCell target);

  const MazeLayout& layout_;
  Rng rng_;
  bool has_plan_ = false;
  std::array<double, 2> target_{};  // the target cell, as coordinates
  std::vector<std::array<double, 2>> waypoints_;
  size_t waypoint_index_ = 0;
  std::array<double, 2> previous_position_{};
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_ENV_WAYPOINT_CONTROLLER_H_
