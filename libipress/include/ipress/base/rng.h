#pragma once
// Seeded pseudo-random generator used everywhere randomness enters ipress (initialisation,
// dropout, noise, simulator randomisation, sampling). xoshiro256** seeded through splitmix64:
// the same seed gives the same stream on every platform and standard library (no
// std::*_distribution, whose output is implementation-defined).
#include <cstdint>

namespace ipress {

class Generator {
 public:
  explicit Generator(uint64_t seed = 0);

  /// Uniform 64-bit integer.
  uint64_t next_u64();
  /// Uniform in [0, 1) with 53 bits of resolution.
  double uniform();
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi);
  /// Uniform integer in [0, n); n must be > 0.
  uint64_t uniform_int(uint64_t n);
  /// Standard normal (Box-Muller, both values used).
  double normal();
  double normal(double mean, double stddev);
  /// True with probability p.
  bool bernoulli(double p);

  /// An independent generator derived from this one's seed and a stream id (for per-episode or
  /// per-thread streams that do not depend on the order in which they are requested).
  static Generator derive(uint64_t seed, uint64_t stream);

 private:
  uint64_t s_[4];
  bool has_spare_normal_ = false;
  double spare_normal_ = 0.0;
};

}  // namespace ipress
