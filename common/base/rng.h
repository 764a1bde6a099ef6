// Rng: a small, fast, fully specified pseudo-random generator (xoshiro256** seeded through
// splitmix64). Unlike std::normal_distribution, every draw is defined here, so a seed gives the
// same stream on every compiler and standard library.
//
// Thread-safety: an Rng is mutable state; use one per thread or job.
#ifndef RTDIFF_COMMON_BASE_RNG_H_
#define RTDIFF_COMMON_BASE_RNG_H_

#include <cstdint>

namespace rtdiff {

// Mixes a 64-bit value (splitmix64 finaliser); used to derive independent seeds, e.g.
// MixSeed(request_seed, job_index).
uint64_t MixSeed(uint64_t seed, uint64_t stream);

class Rng {
 public:
  explicit Rng(uint64_t seed);

  // Uniform 64-bit integer.
  uint64_t NextU64();
  // Uniform in [0, 1).
  double Uniform();
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi);
  // Uniform integer in [0, n); n must be > 0.
  uint64_t UniformInt(uint64_t n);
  // Standard normal N(0, 1) (Box-Muller, caches the second value).
  double Normal();

 private:
  uint64_t s_[4];
  bool has_spare_normal_ = false;
  double spare_normal_ = 0.0;
};

}  // namespace rtdiff

#endif  // RTDIFF_COMMON_BASE_RNG_H_
