// eval/study.h: point estimates and the bootstrap's contract on hand-made data (its numbers are
// held to a numpy implementation in tests/golden/eval_study_numpy_test.cpp).
#include "ipress/eval/study.h"

#include <gtest/gtest.h>

#include <cmath>

#include "ipress/base/error.h"

namespace {

using namespace ipress::eval;

SeedOutcomes seed(std::vector<uint8_t> success, std::vector<double> peak) { return {std::move(success), std::move(peak)}; }

TEST(EvalStudy, SpreadIsTheSampleStandardDeviation) {
  const SeedSpread s = seed_spread({0.9, 0.5, 0.7});
  EXPECT_EQ(s.n, 3);
  EXPECT_NEAR(s.mean, 0.7, 1e-15);
  EXPECT_NEAR(s.sd, 0.2, 1e-15);  // sqrt((0.04 + 0.04 + 0) / 2)
  EXPECT_EQ(seed_spread({0.4}).sd, 0.0);
  EXPECT_EQ(seed_spread({}).n, 0);
}

TEST(EvalStudy, PooledForcesAreTheSuccessfulOnesInOrder) {
  const StrategyOutcomes s = {seed({1, 0, 1}, {3.0, 99.0, 4.0}), seed({0, 1}, {98.0, 5.0})};
  EXPECT_EQ(pooled_successful_forces(s), (std::vector<double>{3.0, 4.0, 5.0}));
}

// Every replicate of a strategy identical to the expert's one value has W1 = 0; a strategy
// without successes never has a W1 and loses every comparison.
TEST(EvalStudy, DegenerateCasesAreExact) {
  const std::vector<double> expert = {3.0, 3.0};
  const StrategyOutcomes same = {seed({1, 1, 1}, {3.0, 3.0, 3.0})};
  const StrategyOutcomes never = {seed({0, 0, 0}, {1.0, 1.0, 1.0}), seed({0, 0, 0}, {2.0, 2.0, 2.0})};
  GeneratorIndexSource source(1);
  const StudyBootstrap b = bootstrap_study({same, never}, expert, {50, true, 0.95}, source);
  ASSERT_TRUE(b.interval[0].has_value());
  EXPECT_EQ(b.interval[0]->first, 0.0);
  EXPECT_EQ(b.interval[0]->second, 0.0);
  EXPECT_EQ(b.undefined[0], 0);
  EXPECT_FALSE(b.interval[1].has_value());
  EXPECT_EQ(b.undefined[1], 50);
  EXPECT_EQ(b.prob_lower(0, 1), 1.0);
  EXPECT_EQ(b.prob_lower(1, 0), 0.0);
  EXPECT_EQ(b.prob_lower(1, 1), 0.5);
}

TEST(EvalStudy, BadInputIsAnError) {
  GeneratorIndexSource source(2);
  const StrategyOutcomes ok = {seed({1, 0}, {3.0, 0.0})};
  EXPECT_THROW(bootstrap_study({ok}, {}, {}, source), ipress::Error);                            // no expert
  EXPECT_THROW(bootstrap_study({StrategyOutcomes{}}, {3.0}, {}, source), ipress::Error);         // no seeds
  EXPECT_THROW(bootstrap_study({{seed({1, 0}, {3.0})}}, {3.0}, {}, source), ipress::Error);      // sizes differ
  EXPECT_THROW(bootstrap_study({{seed({1}, {NAN})}}, {3.0}, {}, source), ipress::Error);         // NaN force
  EXPECT_THROW(bootstrap_study({ok, {seed({1, 1, 1}, {1, 2, 3})}}, {3.0}, {}, source), ipress::Error);  // paired, 2 vs 3
  EXPECT_NO_THROW(bootstrap_study({ok, {seed({1, 1, 1}, {1, 2, 3})}}, {3.0}, {10, false, 0.95}, source));
  EXPECT_THROW(bootstrap_study({ok}, {3.0}, {0, true, 0.95}, source), ipress::Error);  // no replicates
  EXPECT_THROW(bootstrap_study({ok}, {3.0}, {10, true, 1.0}, source), ipress::Error);  // level
  struct Bad : IndexSource {
    int64_t draw(int64_t k) override { return k; }  // one past the range
  } bad;
  EXPECT_THROW(bootstrap_study({ok}, {3.0}, {1, true, 0.95}, bad), ipress::Error);
}

}  // namespace
