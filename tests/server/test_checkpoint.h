// Tiny checkpoints for the coordinator's tests: an untrained width-16, depth-1 model saved with
// SaveCheckpoint, so the repository, FetchCheckpoint and a real Synthesizer all work on it.
#ifndef RTDIFF_TESTS_SERVER_TEST_CHECKPOINT_H_
#define RTDIFF_TESTS_SERVER_TEST_CHECKPOINT_H_

#include <cstdint>
#include <string>

#include "common/model/trajectory_windows.h"

namespace rtdiff::server::testing {

struct TestCheckpointOptions {
  Direction direction = Direction::kReverse;
  int64_t obs_dim = 4;
  int64_t action_dim = 2;
  int64_t horizon = 4;  // ignored for kTransition
  uint64_t seed = 1;
  // Adds an `ood_detector.bin` file (arbitrary bytes): the repository only checks it is listed.
  bool with_ood_file = false;
};

// Writes a checkpoint to `dir` (created; must not exist). Fails the calling test on error.
void WriteTestCheckpoint(const std::string& dir, const TestCheckpointOptions& options = {});

// A fresh empty directory under the test temp dir, unique per call.
std::string MakeTempDir(const std::string& tag);

}  // namespace rtdiff::server::testing

#endif  // RTDIFF_TESTS_SERVER_TEST_CHECKPOINT_H_
