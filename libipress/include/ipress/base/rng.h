#pragma once
// Seeded pseudo-random generator used everywhere randomness enters ipress (initialisation,
// dropout, noise, simulator randomisation, sampling). xoshiro256** seeded through splitmix64:
// the same seed gives the same stream on every platform and standard library (no
// std::*_distribution, whose output is implementation-defined).
#include <cstdint>

namespace ipress {

/// Rows [first, first + n) of a batch of `total` rows, for calls that draw random values per row:
/// they draw them for all total rows, in the order of the whole batch, and keep their n, so that a
/// data-parallel rank's shard gets exactly what the one-process batch would (optim/data_parallel.h).
/// The default (total < 0) means the call's own rows are the whole batch.
struct RowSlice {
  int64_t first = 0;
  int64_t total = -1;
  /// The rows of the whole batch, given the call's own n (checks that the slice fits).
  int64_t rows(int64_t n) const;
  /// The slice of frames_per_row consecutive rows per row (e.g. n_obs_steps images per sample).
  RowSlice times(int64_t frames_per_row) const { return total < 0 ? *this : RowSlice{first * frames_per_row, total * frames_per_row}; }
};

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
