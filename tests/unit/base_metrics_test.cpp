// base/metrics.h against closed forms and independent references (the scipy/numpy fixtures are
// in tests/golden/eval_metrics_scipy_test.cpp).
#include "ipress/base/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "ipress/base/error.h"
#include "ipress/base/rng.h"

namespace {

using ipress::quantile;
using ipress::success_rate;
using ipress::summarize;
using ipress::wasserstein_1d;

std::vector<double> normal_sample(ipress::Generator& g, int n, double mean, double sd) {
  std::vector<double> x(static_cast<size_t>(n));
  for (double& v : x) v = mean + sd * g.normal();
  return x;
}

// Independent reference: W1 = integral over t in (0,1) of |F^-1(t) - G^-1(t)| for equal-weight
// samples; both quantile functions are step functions with breaks at i/n and j/m, so the integral
// is an exact finite sum over the merged breakpoints.
double w1_by_quantile_functions(std::vector<double> x, std::vector<double> y) {
  std::sort(x.begin(), x.end());
  std::sort(y.begin(), y.end());
  const double n = static_cast<double>(x.size()), m = static_cast<double>(y.size());
  size_t i = 0, j = 0;
  double t = 0.0, sum = 0.0;
  while (i < x.size() && j < y.size()) {
    const double next_x = static_cast<double>(i + 1) / n, next_y = static_cast<double>(j + 1) / m;
    const double next = std::min(next_x, next_y);
    sum += (next - t) * std::fabs(x[i] - y[j]);
    t = next;
    if (next_x <= next) ++i;
    if (next_y <= next) ++j;
  }
  return sum;
}

TEST(EvalWasserstein, ShiftedCopyIsTheShift) {
  ipress::Generator g(7);
  for (int n : {1, 2, 5, 40, 333}) {
    const auto x = normal_sample(g, n, 3.0, 1.5);
    for (double c : {0.25, -2.0, 7.5}) {
      std::vector<double> y = x;
      for (double& v : y) v += c;
      EXPECT_NEAR(wasserstein_1d(x, y), std::fabs(c), 1e-12 * (1.0 + std::fabs(c)) * 10) << n << " " << c;
    }
  }
}

TEST(EvalWasserstein, ZeroToItselfSymmetricAndScales) {
  ipress::Generator g(11);
  const auto x = normal_sample(g, 17, 0.0, 2.0);
  const auto y = normal_sample(g, 29, 1.0, 0.5);
  EXPECT_EQ(wasserstein_1d(x, x), 0.0);
  EXPECT_NEAR(wasserstein_1d(x, y), wasserstein_1d(y, x), 1e-14);
  std::vector<double> x3 = x, y3 = y;
  for (double& v : x3) v *= 3.0;
  for (double& v : y3) v *= 3.0;
  EXPECT_NEAR(wasserstein_1d(x3, y3), 3.0 * wasserstein_1d(x, y), 1e-12);
  // a sample against its own values repeated: same distribution
  std::vector<double> xx = x;
  xx.insert(xx.end(), x.begin(), x.end());
  EXPECT_NEAR(wasserstein_1d(x, xx), 0.0, 1e-14);
}

TEST(EvalWasserstein, MatchesQuantileFunctionIntegral) {
  ipress::Generator g(3);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 1 + static_cast<int>(g.uniform_int(50)), m = 1 + static_cast<int>(g.uniform_int(50));
    auto x = normal_sample(g, n, 0.0, 1.0);
    auto y = normal_sample(g, m, g.normal(), 1.0 + g.uniform());
    // ties: round some values to a coarse grid
    if (trial % 2 == 0) {
      for (double& v : x) v = std::round(v * 2.0) / 2.0;
      for (double& v : y) v = std::round(v * 2.0) / 2.0;
    }
    EXPECT_NEAR(wasserstein_1d(x, y), w1_by_quantile_functions(x, y), 1e-12) << n << " vs " << m;
  }
}

TEST(EvalWasserstein, EqualSizesIsMeanAbsoluteSortedDifference) {
  const std::vector<double> x = {5.0, 1.0, 3.0, -2.0};
  const std::vector<double> y = {0.0, 0.0, 10.0, 4.0};
  // sorted: (-2,1,3,5) vs (0,0,4,10): |−2|+1+1+5 = 9 -> 9/4
  EXPECT_NEAR(wasserstein_1d(x, y), 9.0 / 4.0, 1e-15);
  EXPECT_NEAR(wasserstein_1d({3.41}, {6.98}), 3.57, 1e-15);
}

TEST(EvalWasserstein, IntegerWeightsEqualRepeatedValues) {
  const std::vector<double> u = {0.0, 2.0, 5.0}, uw = {1.0, 3.0, 2.0};
  const std::vector<double> u_rep = {0.0, 2.0, 2.0, 2.0, 5.0, 5.0};
  const std::vector<double> v = {1.0, 4.0}, vw = {0.5, 0.5};
  EXPECT_NEAR(wasserstein_1d(u, v, uw, vw), wasserstein_1d(u_rep, v), 1e-14);
  EXPECT_NEAR(wasserstein_1d(u, v, uw, {}), wasserstein_1d(u_rep, v), 1e-14);
}

TEST(EvalWasserstein, BadInputThrows) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(wasserstein_1d({}, {1.0}), ipress::Error);
  EXPECT_THROW(wasserstein_1d({1.0}, {}), ipress::Error);
  EXPECT_THROW(wasserstein_1d({1.0, nan}, {1.0}), ipress::Error);
  EXPECT_THROW(wasserstein_1d({1.0}, {INFINITY}), ipress::Error);
  EXPECT_THROW(wasserstein_1d({1.0, 2.0}, {1.0}, {1.0}), ipress::Error);         // wrong count
  EXPECT_THROW(wasserstein_1d({1.0, 2.0}, {1.0}, {1.0, -1.0}), ipress::Error);   // negative
  EXPECT_THROW(wasserstein_1d({1.0, 2.0}, {1.0}, {0.0, 0.0}), ipress::Error);    // zero sum
  try {
    wasserstein_1d({}, {1.0});
  } catch (const ipress::Error& e) {
    EXPECT_NE(std::string(e.what()).find("undefined"), std::string::npos) << e.what();
  }
}

TEST(EvalQuantile, ClosedForms) {
  EXPECT_EQ(quantile({3.0, 1.0, 2.0}, 0.5), 2.0);
  EXPECT_EQ(quantile({4.0, 1.0, 3.0, 2.0}, 0.5), 2.5);
  EXPECT_EQ(quantile({4.0, 1.0, 3.0, 2.0}, 0.0), 1.0);
  EXPECT_EQ(quantile({4.0, 1.0, 3.0, 2.0}, 1.0), 4.0);
  // h = 3 * 0.25 = 0.75 -> 1 + 0.75 * (2 - 1)
  EXPECT_DOUBLE_EQ(quantile({4.0, 1.0, 3.0, 2.0}, 0.25), 1.75);
  EXPECT_EQ(quantile({-7.0}, 0.3), -7.0);
  const auto s = summarize({1.0, 2.0, 3.0, 4.0, 5.0});
  EXPECT_EQ(s.n, 5);
  EXPECT_EQ(s.min, 1.0);
  EXPECT_EQ(s.q1, 2.0);
  EXPECT_EQ(s.median, 3.0);
  EXPECT_EQ(s.q3, 4.0);
  EXPECT_EQ(s.max, 5.0);
  EXPECT_EQ(s.mean, 3.0);
  EXPECT_THROW(quantile({}, 0.5), ipress::Error);
  EXPECT_THROW(quantile({1.0}, 1.5), ipress::Error);
  EXPECT_THROW(quantile({1.0}, std::nan("")), ipress::Error);
  EXPECT_THROW(summarize({}), ipress::Error);
}

TEST(EvalSuccessRate, ZeroAndAllSuccessesHaveClosedForms) {
  // Beta(1, b) has CDF 1 - (1 - x)^b; Beta(a, 1) has CDF x^a.
  for (int64_t n : {1, 5, 40, 1000}) {
    const double b = static_cast<double>(n + 1);
    const auto none = success_rate(0, n);
    EXPECT_NEAR(none.lower, 1.0 - std::pow(0.975, 1.0 / b), 1e-12) << n;
    EXPECT_NEAR(none.upper, 1.0 - std::pow(0.025, 1.0 / b), 1e-12) << n;
    EXPECT_EQ(none.rate, 0.0);
    const auto all = success_rate(n, n);
    EXPECT_NEAR(all.lower, std::pow(0.025, 1.0 / b), 1e-12) << n;
    EXPECT_NEAR(all.upper, std::pow(0.975, 1.0 / b), 1e-12) << n;
    EXPECT_EQ(all.rate, 1.0);
  }
}

TEST(EvalSuccessRate, ContainsPosteriorMeanAndNarrowsWithN) {
  double previous_width = 1.0;
  for (int64_t n : {4, 10, 20, 40, 100, 400}) {
    const int64_t s = n / 2;
    const auto r = success_rate(s, n);
    EXPECT_DOUBLE_EQ(r.posterior_mean, (s + 1.0) / (n + 2.0));
    EXPECT_LT(r.lower, r.posterior_mean);
    EXPECT_GT(r.upper, r.posterior_mean);
    EXPECT_LT(r.lower, r.rate);
    EXPECT_GT(r.upper, r.rate);
    EXPECT_GE(r.lower, 0.0);
    EXPECT_LE(r.upper, 1.0);
    EXPECT_LT(r.upper - r.lower, previous_width) << n;
    previous_width = r.upper - r.lower;
  }
  // symmetric posterior: s/n = 1/2 gives an interval symmetric about 1/2
  const auto half = success_rate(20, 40);
  EXPECT_NEAR(half.lower + half.upper, 1.0, 1e-12);
  // a 50 % interval is inside the 95 % one
  const auto narrow = success_rate(20, 40, 0.5);
  EXPECT_GT(narrow.lower, half.lower);
  EXPECT_LT(narrow.upper, half.upper);
}

TEST(EvalSuccessRate, Format) {
  EXPECT_EQ(ipress::format_success_rate(success_rate(2, 4)), "50% [15,85]");  // beta.ppf(.025/.975, 3, 3)
  EXPECT_EQ(ipress::format_success_rate(success_rate(0, 8)), "0% [0,34]");
  EXPECT_EQ(ipress::format_success_rate(success_rate(5, 5)), "100% [54,100]");
}

TEST(EvalSuccessRate, BadInputThrows) {
  EXPECT_THROW(success_rate(0, 0), ipress::Error);
  EXPECT_THROW(success_rate(5, 4), ipress::Error);
  EXPECT_THROW(success_rate(-1, 4), ipress::Error);
  EXPECT_THROW(success_rate(1, 4, 1.0), ipress::Error);
  EXPECT_THROW(success_rate(1, 4, 0.0), ipress::Error);
}

}  // namespace
