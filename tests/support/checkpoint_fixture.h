// A tiny real checkpoint, for the tests that serve, cache, inspect or run one: an untrained
// width-16, depth-1 model saved with SaveCheckpoint, so the model repository, FetchCheckpoint, the
// worker's cache and a real Synthesizer all work on it.
#ifndef RTDIFF_TESTS_SUPPORT_CHECKPOINT_FIXTURE_H_
#define RTDIFF_TESTS_SUPPORT_CHECKPOINT_FIXTURE_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "common/model/trajectory_windows.h"

namespace rtdiff {
namespace testing {

struct TinyCheckpointOptions {
  std::string env_name = "maze2d-umaze";
  Direction direction = Direction::kReverse;
  int64_t obs_dim = 4;
  int64_t action_dim = 2;
  int64_t horizon = 4;         // ignored for kTransition
  int64_t sampling_steps = 4;  // the manifest's default number of sampling steps
  uint64_t seed = 5;           // the weights' initialisation and the 20 pool states
  // Adds an `ood_detector.bin` file (arbitrary bytes): the repository only checks it is listed.
  bool with_ood_file = false;
};

// Saves the checkpoint into `dir` (created; must not exist) and returns its digest,
// sha256(manifest.json). The state pool holds 20 states, the fourth of them terminal; the
// training summary records one step.
absl::StatusOr<std::string> MakeTinyCheckpoint(const std::string& dir,
                                               const TinyCheckpointOptions& options = {});

}  // namespace testing
}  // namespace rtdiff

#endif  // RTDIFF_TESTS_SUPPORT_CHECKPOINT_FIXTURE_H_
