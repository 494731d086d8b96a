// eval/study.h against a numpy/scipy implementation of its documented bootstrap
// (scripts/golden/eval.py, "study.*"): the same index stream gives the same replicate W1 values,
// percentile intervals, undefined counts and pairwise probabilities (1e-9); the library's own
// generator at 4000 replicates gives intervals within Monte-Carlo error of numpy's at 20 000.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/eval/study.h"
#include "support/golden.h"

namespace {

using ipress::eval::StrategyOutcomes;

const ipress::io::SafetensorsFile& fixture() {
  static const ipress::io::SafetensorsFile f = golden::load_fixture("eval_metrics.safetensors");
  return f;
}

std::vector<double> f64(const std::string& name) {
  const ipress::io::SafetensorsEntry& e = fixture().at(name);
  EXPECT_EQ(e.dtype, ipress::io::DType::F64) << name;
  std::vector<double> out(static_cast<size_t>(e.numel()));
  std::memcpy(out.data(), e.bytes.data(), out.size() * sizeof(double));
  return out;
}

struct Case {
  std::vector<double> expert;
  std::vector<StrategyOutcomes> strategies;
  ipress::eval::BootstrapOptions options;
};

Case load_case(const std::string& name) {
  const std::string p = "study." + name + ".";
  Case c;
  c.expert = f64(p + "expert");
  const auto params = f64(p + "params");
  c.options.replicates = static_cast<int64_t>(params.at(0));
  c.options.paired = params.at(1) != 0;
  c.options.level = params.at(2);
  for (int k = 0; fixture().contains(p + "s" + std::to_string(k) + ".success"); ++k) {
    const std::string s = p + "s" + std::to_string(k) + ".";
    const auto& shape = fixture().at(s + "success").shape;
    const auto succ = f64(s + "success"), peak = f64(s + "peak");
    StrategyOutcomes st(static_cast<size_t>(shape.at(0)));
    const size_t n = static_cast<size_t>(shape.at(1));
    for (size_t seed = 0; seed < st.size(); ++seed)
      for (size_t i = 0; i < n; ++i) {
        st[seed].success.push_back(succ[seed * n + i] != 0 ? 1 : 0);
        st[seed].peak_fz_n.push_back(peak[seed * n + i]);
      }
    c.strategies.push_back(std::move(st));
  }
  return c;
}

// The fixture's recorded stream, draw by draw; fails the test if the library asks for a range the
// reference did not draw from.
class StreamSource : public ipress::eval::IndexSource {
 public:
  explicit StreamSource(std::vector<double> draws) : draws_(std::move(draws)) {}
  int64_t draw(int64_t k) override {
    if (next_ >= draws_.size()) throw ipress::Error("stream exhausted");
    const int64_t v = static_cast<int64_t>(draws_[next_++]);
    EXPECT_LT(v, k) << "draw " << next_ - 1;
    return v;
  }
  size_t used() const { return next_; }
  size_t size() const { return draws_.size(); }

 private:
  std::vector<double> draws_;
  size_t next_ = 0;
};

class StudyNumpy : public ::testing::TestWithParam<std::string> {};

TEST_P(StudyNumpy, SameDrawsSameReplicatesIntervalsAndProbabilities) {
  const std::string p = "study." + GetParam() + ".";
  const Case c = load_case(GetParam());
  ASSERT_GE(c.strategies.size(), 2u);
  StreamSource source(f64(p + "draws"));
  const auto b = ipress::eval::bootstrap_study(c.strategies, c.expert, c.options, source);
  EXPECT_EQ(source.used(), source.size()) << "the library consumed another number of draws than the reference";
  const size_t K = c.strategies.size(), B = static_cast<size_t>(c.options.replicates);
  const auto w = f64(p + "w1"), interval = f64(p + "interval"), undefined = f64(p + "undefined"),
             prob = f64(p + "prob_lower");
  ASSERT_EQ(b.w1.size(), K);
  int64_t undefined_seen = 0;
  for (size_t k = 0; k < K; ++k) {
    for (size_t r = 0; r < B; ++r) {
      const double ref = w[k * B + r];
      if (std::isnan(ref)) {
        EXPECT_FALSE(b.w1[k][r].has_value()) << k << " " << r;
      } else {
        ASSERT_TRUE(b.w1[k][r].has_value()) << k << " " << r;
        EXPECT_NEAR(*b.w1[k][r], ref, 1e-9) << k << " " << r;
      }
    }
    EXPECT_EQ(b.undefined[k], static_cast<int64_t>(undefined[k])) << k;
    undefined_seen += b.undefined[k];
    ASSERT_TRUE(b.interval[k].has_value()) << k;
    EXPECT_NEAR(b.interval[k]->first, interval[2 * k], 1e-9) << k;
    EXPECT_NEAR(b.interval[k]->second, interval[2 * k + 1], 1e-9) << k;
    for (size_t j = 0; j < K; ++j) EXPECT_NEAR(b.prob_lower(k, j), prob[k * K + j], 1e-12) << k << " vs " << j;
  }
  if (GetParam() == "paired") {
    EXPECT_GT(undefined_seen, 0) << "the case is meant to exercise undefined replicates";
  }
}

TEST_P(StudyNumpy, OwnGeneratorAgreesWithinMonteCarloError) {
  const std::string p = "study." + GetParam() + ".";
  Case c = load_case(GetParam());
  c.options.replicates = 4000;
  ipress::eval::GeneratorIndexSource source(12345);
  const auto b = ipress::eval::bootstrap_study(c.strategies, c.expert, c.options, source);
  const auto big = f64(p + "big_interval");
  for (size_t k = 0; k < c.strategies.size(); ++k) {
    ASSERT_TRUE(b.interval[k].has_value());
    // ~5 standard errors of a 2.5 % / 97.5 % quantile at 4000 replicates for these spreads
    const double tol = 0.08 + 0.04 * (big[2 * k + 1] - big[2 * k]);
    std::printf("strategy %zu: interval [%.4f, %.4f] at 4000 replicates, numpy [%.4f, %.4f] at 20000\n", k,
                b.interval[k]->first, b.interval[k]->second, big[2 * k], big[2 * k + 1]);
    EXPECT_NEAR(b.interval[k]->first, big[2 * k], tol) << k;
    EXPECT_NEAR(b.interval[k]->second, big[2 * k + 1], tol) << k;
  }
  // and the same seed gives the same replicates
  ipress::eval::GeneratorIndexSource again(12345);
  const auto b2 = ipress::eval::bootstrap_study(c.strategies, c.expert, c.options, again);
  EXPECT_EQ(b2.w1, b.w1);
}

INSTANTIATE_TEST_SUITE_P(Cases, StudyNumpy, ::testing::Values(std::string("paired"), std::string("unpaired")));

}  // namespace
