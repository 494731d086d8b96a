#pragma once
// Statistics over training seeds: what the multi-seed study (`ipress pipeline --seeds N`, or
// `wasserstein-report` given several evaluations of one policy) reports per strategy.
//
// Data: a strategy is S >= 1 training seeds, each evaluated on n rollouts; rollout i of every
// evaluation starts from start pose i when the evaluations share their evaluation seed (the
// pipeline's design: "paired"). Per rollout: success and peak force (used where successful).
//
// Point estimates: per-seed success rate and W1 to the expert; the pooled success rate over all
// S * n rollouts (Beta(1,1) credible interval, base/metrics.h); mean and sample standard deviation
// (n - 1) of the per-seed values; the pooled W1 between all successful rollouts of all seeds and
// the expert's successful demonstrations.
//
// Bootstrap (percentile intervals, B replicates, one joint resampling for all strategies). Each
// replicate draws, in this order, through an IndexSource (draw(k): uniform on {0, ..., k-1}):
//   1. m indices into the expert's m peak forces (with replacement);
//   2. for each strategy in order, S_k indices into its seeds (with replacement);
//   3. paired: n start-pose indices, shared by every drawn seed of every strategy (the two-way,
//      "pigeonhole" bootstrap of a seeds x start-poses design, Owen 2007, which keeps the
//      correlation of rollouts from one start pose); unpaired: for each strategy, for each drawn
//      seed slot, n rollout indices of that seed.
// The replicate's W1 of a strategy is between the successful rollouts of its drawn (seed, pose)
// cells and the drawn expert sample; none of them successful -> undefined (counted; intervals are
// over the defined replicates; in a comparison an undefined W1 is larger than any defined one, and
// two undefined ones tie). P(W1_a < W1_b) = fraction of replicates with W1_a < W1_b, ties 1/2.
// Known weaknesses: W1 of finite samples is biased upwards (two samples of one distribution have
// W1 > 0), and the n-out-of-n bootstrap is not consistent where the true W1 is 0 (Sommerfeld &
// Munk 2016, JRSS B 80(1)); intervals near 0 mean "as close as these sample sizes can tell".
// The intervals are conditional on the one set of demonstrations and detector the seeds share.
//
// Errors (ipress::Error): a strategy without seeds, seeds with different rollout counts in paired
// mode, success/force vectors of different sizes, an empty expert sample, non-finite forces of
// successful rollouts, B < 1, a level outside (0, 1), an index source answering out of range.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ipress/base/metrics.h"
#include "ipress/base/rng.h"

namespace ipress::eval {

/// One training seed's evaluation: per rollout, in rollout order.
struct SeedOutcomes {
  std::vector<uint8_t> success;   // 1 = pressed and retracted
  std::vector<double> peak_fz_n;  // peak vertical force [N]; read only where success
};
using StrategyOutcomes = std::vector<SeedOutcomes>;  // one entry per training seed

/// The peak forces of the successful rollouts, all seeds pooled in seed then rollout order.
std::vector<double> pooled_successful_forces(const StrategyOutcomes& s);

struct SeedSpread {
  double mean = 0, sd = 0;  // sd: sample standard deviation (n - 1); 0 for one value
  int64_t n = 0;            // number of values (seeds, or seeds with a defined W1)
};
/// Mean and sample standard deviation; n = 0 (mean, sd 0) for an empty list.
SeedSpread seed_spread(const std::vector<double>& values);

class IndexSource {
 public:
  virtual ~IndexSource() = default;
  /// Uniform on {0, ..., k - 1} (k >= 1).
  virtual int64_t draw(int64_t k) = 0;
};

/// IndexSource over an ipress::Generator seeded once: the same seed gives the same replicates.
class GeneratorIndexSource : public IndexSource {
 public:
  explicit GeneratorIndexSource(uint64_t seed) : gen_(seed) {}
  int64_t draw(int64_t k) override;

 private:
  Generator gen_;
};

struct BootstrapOptions {
  int64_t replicates = 2000;
  bool paired = true;
  double level = 0.95;
};

/// The bootstrap of every strategy's pooled W1, jointly (see the header comment).
struct StudyBootstrap {
  int64_t replicates = 0;
  bool paired = true;
  double level = 0.95;
  /// [strategy][replicate] W1, nullopt where undefined.
  std::vector<std::vector<std::optional<double>>> w1;
  /// Per strategy: the percentile interval over the defined replicates (nullopt if none is defined)
  /// and the number of undefined replicates.
  std::vector<std::optional<std::pair<double, double>>> interval;
  std::vector<int64_t> undefined;
  /// P(W1_a < W1_b) for strategies a, b (ties 1/2; 0.5 on the diagonal).
  double prob_lower(size_t a, size_t b) const;
};

StudyBootstrap bootstrap_study(const std::vector<StrategyOutcomes>& strategies, const std::vector<double>& expert,
                               const BootstrapOptions& options, IndexSource& source);

}  // namespace ipress::eval
