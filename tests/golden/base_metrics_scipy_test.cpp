// base/metrics.h against scipy.stats.wasserstein_distance, scipy.stats.beta.ppf and numpy.quantile
// (fixtures from scripts/golden/eval.py, stored as F64). Tolerance: 1e-9 absolute, as issue #7 asks.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "ipress/base/metrics.h"
#include "support/golden.h"

namespace {

using ipress::io::DType;

constexpr double kTol = 1e-9;

// The fixture stores little-endian F64; this machine (x86-64) is little-endian too.
std::vector<double> f64(const ipress::io::SafetensorsFile& f, const std::string& name) {
  const ipress::io::SafetensorsEntry& e = f.at(name);
  EXPECT_EQ(e.dtype, DType::F64) << name;
  std::vector<double> out(static_cast<size_t>(e.numel()));
  std::memcpy(out.data(), e.bytes.data(), out.size() * sizeof(double));
  return out;
}

const ipress::io::SafetensorsFile& fixture() {
  static const ipress::io::SafetensorsFile f = golden::load_fixture("eval_metrics.safetensors");
  return f;
}

std::vector<std::string> cases_with_prefix(const std::string& prefix, const std::string& suffix) {
  std::vector<std::string> out;
  for (const std::string& n : fixture().names())
    if (n.rfind(prefix, 0) == 0 && n.size() > suffix.size() && n.compare(n.size() - suffix.size(), suffix.size(), suffix) == 0)
      out.push_back(n.substr(prefix.size(), n.size() - prefix.size() - suffix.size()));
  return out;
}

TEST(EvalMetricsScipy, WassersteinMatchesScipy) {
  const auto cases = cases_with_prefix("w.", ".distance");
  ASSERT_GE(cases.size(), 8u);
  for (const std::string& c : cases) {
    const std::string p = "w." + c + ".";
    const auto u = f64(fixture(), p + "u");
    const auto v = f64(fixture(), p + "v");
    const double ref = f64(fixture(), p + "distance").at(0);
    std::vector<double> uw, vw;
    if (fixture().contains(p + "uw")) {
      uw = f64(fixture(), p + "uw");
      vw = f64(fixture(), p + "vw");
    }
    EXPECT_NEAR(ipress::wasserstein_1d(u, v, uw, vw), ref, kTol) << c;
    // and with the arguments swapped (W1 is symmetric)
    EXPECT_NEAR(ipress::wasserstein_1d(v, u, vw, uw), ref, kTol) << c << " (swapped)";
  }
}

TEST(EvalMetricsScipy, CredibleIntervalMatchesBetaPpf) {
  const auto s = f64(fixture(), "beta.successes");
  const auto n = f64(fixture(), "beta.trials");
  const auto lo = f64(fixture(), "beta.lower");
  const auto hi = f64(fixture(), "beta.upper");
  ASSERT_EQ(s.size(), n.size());
  ASSERT_GE(s.size(), 10u);
  for (size_t i = 0; i < s.size(); ++i) {
    const auto r = ipress::success_rate(static_cast<int64_t>(s[i]), static_cast<int64_t>(n[i]));
    EXPECT_NEAR(r.lower, lo[i], kTol) << s[i] << "/" << n[i];
    EXPECT_NEAR(r.upper, hi[i], kTol) << s[i] << "/" << n[i];
  }
}

TEST(EvalMetricsScipy, QuantileMatchesNumpyLinear) {
  const auto levels = f64(fixture(), "q.levels");
  const auto cases = cases_with_prefix("q.", ".values");
  ASSERT_GE(cases.size(), 5u);
  for (const std::string& c : cases) {
    const auto x = f64(fixture(), "q." + c + ".x");
    const auto ref = f64(fixture(), "q." + c + ".values");
    ASSERT_EQ(ref.size(), levels.size());
    for (size_t k = 0; k < levels.size(); ++k)
      EXPECT_NEAR(ipress::quantile(x, levels[k]), ref[k], kTol) << c << " q=" << levels[k];
  }
}

}  // namespace
