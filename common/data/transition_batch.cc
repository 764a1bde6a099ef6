#include "common/data/transition_batch.h"

#include <algorithm>
#include <cstring>

namespace rtdiff {

TransitionBatch TransitionBatch::Empty(int64_t obs_dim, int64_t action_dim) {
  return Sized(obs_dim, action_dim, 0);
}

TransitionBatch TransitionBatch::Sized(int64_t obs_dim, int64_t action_dim, int64_t n) {
  TransitionBatch b;
  b.observations = FloatMatrix(n, obs_dim);
  b.actions = FloatMatrix(n, action_dim);
  b.next_observations = FloatMatrix(n, obs_dim);
  b.rewards.resize(static_cast<size_t>(n));
  b.terminals.resize(static_cast<size_t>(n));
  b.timeouts.resize(static_cast<size_t>(n));
  return b;
}

void TransitionBatch::Append(const TransitionBatch& other, int64_t max_transitions) {
  // Sized once, then each trajectory's rows (contiguous in `other`) copied as blocks.
  int64_t added = 0;
  size_t kept_trajectories = 0;
  for (const TrajectoryRecord& t : other.trajectories) {
    if (added >= max_transitions) break;  // full: the rest of `other` is dropped
    added += std::min(t.length, max_transitions - added);
    ++kept_trajectories;
  }
  const int64_t ds = observations.cols, da = actions.cols, base = size();
  observations.rows = actions.rows = next_observations.rows = base + added;
  observations.data.resize(static_cast<size_t>((base + added) * ds));
  actions.data.resize(static_cast<size_t>((base + added) * da));
  next_observations.data.resize(static_cast<size_t>((base + added) * ds));
  rewards.resize(static_cast<size_t>(base + added));
  terminals.resize(static_cast<size_t>(base + added));
  timeouts.resize(static_cast<size_t>(base + added));
  trajectories.reserve(trajectories.size() + kept_trajectories);
  int64_t at = base, budget = max_transitions;
  for (size_t i = 0; i < kept_trajectories; ++i) {
    const TrajectoryRecord& t = other.trajectories[i];
    TrajectoryRecord record = t;
    record.first_transition = at;
    record.length = std::min(t.length, budget);
    const int64_t src = t.first_transition, n = record.length;
    if (n > 0) {
      std::memcpy(observations.row(at), other.observations.row(src), sizeof(float) * n * ds);
      if (da > 0) std::memcpy(actions.row(at), other.actions.row(src), sizeof(float) * n * da);
      std::memcpy(next_observations.row(at), other.next_observations.row(src),
                  sizeof(float) * n * ds);
      std::copy_n(other.rewards.begin() + src, n, rewards.begin() + at);
      std::copy_n(other.terminals.begin() + src, n, terminals.begin() + at);
      std::fill_n(timeouts.begin() + at, n, uint8_t{0});
      if (terminals[at + n - 1] == 0) timeouts[at + n - 1] = 1;  // the (possibly new) last one
    }
    at += n;
    budget -= n;
    trajectories.push_back(record);
  }
}

Dataset TransitionBatch::ToDataset() const {
  Dataset d;
  d.observations = observations;
  d.actions = actions;
  d.next_observations = next_observations;
  d.rewards = rewards;
  d.terminals = terminals;
  d.timeouts = timeouts;
  return d;
}

}  // namespace rtdiff
