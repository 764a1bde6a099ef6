// OodDetector::Load on arbitrary bytes, as a worker loads `ood_detector.bin` from a checkpoint:
// every outcome is a detector or FAILED_PRECONDITION naming the file, never a crash; a detector
// that loads scores states without crashing, and a state's distance is finite and ≥ 0 or +inf
// (the documented answer for a non-finite state). The corpus holds a real detector file (obs_dim
// 4, "raw" features); the state dimension is taken from the input's first byte.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "common/data/dataset.h"
#include "common/ood/ood_detector.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/rtdiff_fuzz_ood." + std::to_string(::getpid()) + ".bin";
  if (size == 0) return 0;
  const int64_t obs_dim = (data[0] % 2 == 0) ? 4 : 1 + data[0] % 32;
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data) + 1, static_cast<std::streamsize>(size - 1));
  }
  const auto detector = rtdiff::OodDetector::Load(path, obs_dim);
  std::remove(path.c_str());
  if (!detector.ok()) {
    if (detector.status().code() != absl::StatusCode::kFailedPrecondition ||
        detector.status().message().rfind(path, 0) != 0) {
      std::fprintf(stderr, "unexpected error: %s\n", detector.status().ToString().c_str());
      std::abort();
    }
    return 0;
  }
  rtdiff::FloatMatrix states(3, obs_dim);
  for (int64_t c = 0; c < obs_dim; ++c) {
    states.at(0, c) = 0.5f * static_cast<float>(c);
    states.at(1, c) = -3.0f;
    states.at(2, c) = c == 0 ? NAN : 1.0f;
  }
  for (const double d : (*detector)->NormalizedDistance(states)) {
    if (std::isnan(d) || d < 0) std::abort();
  }
  return 0;
}
