#include "common/env/danger_strip_env.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace rtdiff {
namespace {

constexpr double kWaypointJitter = 0.5;
constexpr double kWaypointReach = 0.5;
constexpr double kAboveGoalY = 9.6;
constexpr double kAboveGoalJitterX = 0.25;
constexpr double kAboveGoalJitterY = 0.15;
constexpr int kLegs = 4;

double ClipToArena(double v) { return std::clamp(v, 0.0, kDangerStripArenaSize); }

DangerStripState ClipState(const DangerStripState& s) {
  return {ClipToArena(s[0]), ClipToArena(s[1])};
}

bool RowInDangerStrip(const float* s) { return InDangerStrip(s[0], s[1]); }
bool RowInGap(const float* s) { return InDangerStripGap(s[0], s[1]); }

}  // namespace

bool InDangerStrip(double x, double y) { return kDangerStrip.Contains(x, y); }

bool InDangerStripGoal(double x, double y) {
  return DangerStripGoalDistance(x, y) <= kDangerStripGoalRadius;
}

bool InDangerStripGap(double x, double y) {
  return x >= 0.0 && x < kDangerStripRightCorridor.x_min && y > kDangerStripBottomCorridor.y_max &&
         y < kDangerStripTopCorridor.y_min;
}

double DangerStripGoalDistance(double x, double y) {
  return std::hypot(x - kDangerStripGoalX, y - kDangerStripGoalY);
}

DangerStripStep DangerStripTransition(const DangerStripState& s_in, const DangerStripAction& a) {
  const DangerStripState s = ClipState(s_in);
  DangerStripStep step;
  for (int i = 0; i < 2; ++i) {
    step.state[i] = ClipToArena(s[i] + kDangerStripMaxStep * std::clamp(a[i], -1.0, 1.0));
  }
  const double x = step.state[0], y = step.state[1];
  if (InDangerStrip(x, y)) {
    step.reward = kDangerStripReward;
    step.terminal = true;
  } else if (InDangerStripGoal(x, y)) {
    step.reward = kDangerStripApproachReward;
    step.terminal = true;
  } else if (DangerStripGoalDistance(x, y) < DangerStripGoalDistance(s[0], s[1])) {
    step.reward = kDangerStripApproachReward;
  }
  return step;
}

DangerStripState DangerStripEnv::Reset(uint64_t seed) {
  Rng rng(seed);
  return Reset(rng);
}

DangerStripState DangerStripEnv::Reset(Rng& rng) {
  const double x = rng.Uniform(kDangerStripStart.x_min, kDangerStripStart.x_max);
  const double y = rng.Uniform(kDangerStripStart.y_min, kDangerStripStart.y_max);
  state_ = {x, y};
  elapsed_steps_ = 0;
  return state_;
}

DangerStripStep DangerStripEnv::Step(const DangerStripAction& action) {
  DangerStripStep step = DangerStripTransition(state_, action);
  state_ = step.state;
  ++elapsed_steps_;
  step.truncated = !step.terminal && elapsed_steps_ >= kDangerStripEpisodeLimit;
  return step;
}

void DangerStripEnv::SetState(const DangerStripState& state) { state_ = ClipState(state); }

absl::StatusOr<Dataset> GenerateDangerStripDataset(const DangerStripDatasetOptions& options) {
  if (options.episodes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("episodes: must be >= 1, got ", options.episodes));
  }
  if (!(options.action_noise >= 0.0) || !std::isfinite(options.action_noise)) {
    return absl::InvalidArgumentError(
        absl::StrCat("action_noise: must be a finite value >= 0, got ", options.action_noise));
  }
  const DangerStripBox corridors[kLegs] = {kDangerStripBottomCorridor, kDangerStripRightCorridor,
                                           kDangerStripTopCorridor, kDangerStripTopCorridor};
  Rng rng(options.seed);
  DangerStripEnv env;
  std::vector<float> obs, act, next;
  Dataset d;
  for (int64_t episode = 0; episode < options.episodes; ++episode) {
    DangerStripState s = env.Reset(rng);
    const DangerStripState waypoints[kLegs] = {
        {9.0 + rng.Uniform(-kWaypointJitter, kWaypointJitter),
         1.0 + rng.Uniform(-kWaypointJitter, kWaypointJitter)},
        {9.0 + rng.Uniform(-kWaypointJitter, kWaypointJitter),
         9.0 + rng.Uniform(-kWaypointJitter, kWaypointJitter)},
        {kDangerStripGoalX + rng.Uniform(-kAboveGoalJitterX, kAboveGoalJitterX),
         kAboveGoalY + rng.Uniform(-kAboveGoalJitterY, kAboveGoalJitterY)},
        {kDangerStripGoalX, kDangerStripGoalY}};
    int leg = 0;
    for (;;) {
      while (leg < kLegs - 1 &&
             std::hypot(s[0] - waypoints[leg][0], s[1] - waypoints[leg][1]) <= kWaypointReach) {
        ++leg;
      }
      const DangerStripState& w = waypoints[leg];
      DangerStripAction clean, noisy;
      for (int i = 0; i < 2; ++i) {
        clean[i] = std::clamp((w[i] - s[i]) / kDangerStripMaxStep, -1.0, 1.0);
        noisy[i] = std::clamp(clean[i] + options.action_noise * rng.Normal(), -1.0, 1.0);
      }
      const DangerStripState proposed = DangerStripTransition(s, noisy).state;
      const DangerStripAction& a =
          corridors[leg].Contains(proposed[0], proposed[1]) ? noisy : clean;
      const DangerStripStep step = env.Step(a);
      obs.insert(obs.end(), {static_cast<float>(s[0]), static_cast<float>(s[1])});
      act.insert(act.end(), {static_cast<float>(a[0]), static_cast<float>(a[1])});
      next.insert(next.end(),
                  {static_cast<float>(step.state[0]), static_cast<float>(step.state[1])});
      d.rewards.push_back(static_cast<float>(step.reward));
      d.terminals.push_back(step.terminal ? 1 : 0);
      d.timeouts.push_back(step.truncated ? 1 : 0);
      s = step.state;
      if (step.terminal || step.truncated) break;
    }
  }
  const int64_t rows = static_cast<int64_t>(d.rewards.size());
  d.observations = FloatMatrix(rows, 2);
  d.observations.data = std::move(obs);
  d.actions = FloatMatrix(rows, 2);
  d.actions.data = std::move(act);
  d.next_observations = FloatMatrix(rows, 2);
  d.next_observations.data = std::move(next);
  d.env_name = kDangerStripEnvName;
  return d;
}

absl::StatusOr<DangerStripVisits> CountDangerStripVisits(const Dataset& dataset) {
  if (dataset.obs_dim() != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("observations: ", dataset.obs_dim(), " columns, expected 2 (x, y)"));
  }
  if (dataset.next_observations.rows != dataset.size()) {
    return absl::InvalidArgumentError("next_observations: required (one row per observation)");
  }
  DangerStripVisits v;
  v.transitions = dataset.size();
  for (int64_t t = 0; t < dataset.size(); ++t) {
    const float* s = dataset.observations.row(t);
    const float* s_next = dataset.next_observations.row(t);
    const bool danger = RowInDangerStrip(s_next);
    const bool gap = RowInGap(s_next);
    v.danger_states += danger;
    v.danger_entries += danger && !RowInDangerStrip(s);
    v.gap_states += gap;
    v.gap_entries += gap && !RowInGap(s);
  }
  for (const EpisodeRange& e : SplitEpisodes(dataset)) {
    ++v.trajectories;
    for (int64_t t = e.begin; t < e.end; ++t) {
      if (RowInDangerStrip(dataset.observations.row(t)) ||
          RowInDangerStrip(dataset.next_observations.row(t))) {
        ++v.trajectories_in_danger;
        break;
      }
    }
  }
  return v;
}

}  // namespace rtdiff
