// TransitionBatch: synthetic transitions in D4RL form plus the trajectories they came from — the
// plain data that synthesis produces, the wire carries, the coordinator orders and trainers read.
// It needs nothing of the engine, so the service and the clients depend only on this.
//
// Thread-safety: plain data.
#ifndef RTDIFF_COMMON_DATA_TRANSITION_BATCH_H_
#define RTDIFF_COMMON_DATA_TRANSITION_BATCH_H_

#include <cstdint>
#include <vector>

#include "common/data/dataset.h"

namespace rtdiff {

// Where one trajectory came from and how long it is.
struct TrajectoryRecord {
  int64_t job = 0;
  uint64_t job_seed = 0;
  int64_t state_index = 0;       // which of the job's K initial states (0..K−1)
  int64_t noise_index = 0;       // 0..n−1
  int64_t length = 0;            // transitions kept (after truncation and the exact-N cut)
  int64_t first_transition = 0;  // offset of its first transition in the batch
  float cut_distance = -1;       // d of the first state past dis_M, or −1 when nothing was cut
};

// Transitions in D4RL form plus their trajectories. The last transition of every trajectory
// carries `timeouts = 1` unless it is terminal, so SplitEpisodes() recovers trajectories.
struct TransitionBatch {
  FloatMatrix observations, actions, next_observations;
  std::vector<float> rewards;
  std::vector<uint8_t> terminals, timeouts;
  std::vector<TrajectoryRecord> trajectories;

  // No transitions, with the arrays' widths set (obs_dim, action_dim).
  static TransitionBatch Empty(int64_t obs_dim, int64_t action_dim);
  // `n` zeroed transitions, every array sized, no trajectories.
  static TransitionBatch Sized(int64_t obs_dim, int64_t action_dim, int64_t n);

  int64_t size() const { return observations.rows; }
  // Appends `other`'s trajectories in order until `max_transitions` transitions were added: the
  // last one may be cut short (its length says how many were kept, its last kept transition
  // carries the timeout mark) and the trajectories after it are dropped.
  void Append(const TransitionBatch& other, int64_t max_transitions);
  // The transitions as a Dataset (timeouts mark trajectory ends).
  Dataset ToDataset() const;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_DATA_TRANSITION_BATCH_H_
