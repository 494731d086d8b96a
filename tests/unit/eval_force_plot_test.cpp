// eval/force_plot.h: the kernel density and bandwidth against closed forms, and the SVG's content.
#include "ipress/eval/force_plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "ipress/base/error.h"

namespace {

using ipress::eval::ForceSeries;
using ipress::eval::force_plot_svg;
using ipress::eval::gaussian_kde;
using ipress::eval::silverman_bandwidth;

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(EvalForcePlot, KdeIsANormalisedMixtureOfGaussians) {
  const std::vector<double> v = {1.0, 2.0, 2.5, 6.0};
  const double h = 0.7;
  // one point: the normal density
  EXPECT_NEAR(gaussian_kde({0.0}, 1.0, 0.0), 1.0 / std::sqrt(2.0 * M_PI), 1e-15);
  EXPECT_NEAR(gaussian_kde({3.0}, 2.0, 5.0), std::exp(-0.5) / (2.0 * std::sqrt(2.0 * M_PI)), 1e-15);
  // integrates to 1 (midpoint rule over +-10 h beyond the data)
  double integral = 0.0;
  const double a = -6.0, b = 13.0, dx = 1e-3;
  for (double x = a + dx / 2; x < b; x += dx) integral += gaussian_kde(v, h, x) * dx;
  EXPECT_NEAR(integral, 1.0, 1e-6);
  EXPECT_THROW(gaussian_kde({}, 1.0, 0.0), ipress::Error);
  EXPECT_THROW(gaussian_kde(v, 0.0, 0.0), ipress::Error);
}

TEST(EvalForcePlot, SilvermanBandwidth) {
  // 1..5: sd = sqrt(2.5), IQR = 4 - 2 = 2 -> 2/1.34 < sd, so h = 0.9 * (2/1.34) * 5^-0.2
  const std::vector<double> v = {5.0, 1.0, 4.0, 2.0, 3.0};
  EXPECT_NEAR(silverman_bandwidth(v), 0.9 * (2.0 / 1.34) * std::pow(5.0, -0.2), 1e-14);
  // zero IQR but spread: falls back to sd
  const std::vector<double> w = {1.0, 1.0, 1.0, 1.0, 1.0, 9.0};
  double mean = 14.0 / 6.0, var = 0.0;
  for (double x : w) var += (x - mean) * (x - mean);
  EXPECT_NEAR(silverman_bandwidth(w), 0.9 * std::sqrt(var / 5.0) * std::pow(6.0, -0.2), 1e-14);
  // no spread at all: still positive
  EXPECT_GT(silverman_bandwidth({4.0, 4.0}), 0.0);
  EXPECT_GT(silverman_bandwidth({0.0}), 0.0);
  EXPECT_THROW(silverman_bandwidth({}), ipress::Error);
}

TEST(EvalForcePlot, SvgHasEveryRowPointAndLabelInOrder) {
  const std::vector<ForceSeries> series = {
      {"expert  SR 100% [93,100]", {3.1, 3.4, 3.5, 3.9, 2.8}},
      {"a <b> & \"c\"  SR 50% [25,75]  W=2.5 N", {5.0, 6.5, 7.25}},
      {"empty  SR 0% [0,34]  W undefined", {}},
  };
  const std::string svg = force_plot_svg(series);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_EQ(count(svg, "<svg "), 1u);
  EXPECT_EQ(count(svg, "</svg>"), 1u);
  EXPECT_EQ(count(svg, "<circle "), 8u);  // one per value
  EXPECT_EQ(count(svg, "<path "), 2u);    // one violin per non-empty row
  EXPECT_NE(svg.find("a &lt;b&gt; &amp; &quot;c&quot;"), std::string::npos);  // labels escaped
  EXPECT_EQ(svg.find("<b>"), std::string::npos);
  EXPECT_NE(svg.find("no successful rollouts"), std::string::npos);
  EXPECT_LT(svg.find("expert  SR"), svg.find("a &lt;b&gt;"));
  EXPECT_LT(svg.find("a &lt;b&gt;"), svg.find("empty  SR"));
  // ticks 0, 1, ..., cover the largest value
  EXPECT_NE(svg.find(">0</text>"), std::string::npos);
  EXPECT_NE(svg.find(">8</text>"), std::string::npos);
  EXPECT_EQ(svg.find("nan"), std::string::npos);
  // deterministic
  EXPECT_EQ(svg, force_plot_svg(series));
}

TEST(EvalForcePlot, BadInputThrows) {
  EXPECT_THROW(force_plot_svg({}), ipress::Error);
  EXPECT_THROW(force_plot_svg({{"x", {1.0, std::numeric_limits<double>::quiet_NaN()}}}), ipress::Error);
  // all rows empty still draws an axis
  EXPECT_NO_THROW(force_plot_svg({{"x", {}}}));
}

}  // namespace

namespace {

TEST(EvalForcePlot, GroupedPointsGetAShapeEachAndALegend) {
  ForceSeries s;
  s.label = "policy over 3 seeds";
  s.values = {3.0, 3.5, 4.0, 4.5, 5.0, 6.0};
  s.groups = {0, 0, 1, 1, 2, 2};
  s.group_names = {"seed 1", "seed 2", "seed 3"};
  const std::string svg = force_plot_svg({s});
  // seed 1: circles (2 points + its legend marker), seed 2: squares, seed 3: triangles
  EXPECT_EQ(count(svg, "<circle"), 3u) << svg;
  EXPECT_EQ(count(svg, "<rect x=") - count(svg, "fill=\"white\"") - count(svg, "fill=\"#f5f5f5\""), 3u) << svg;
  EXPECT_NE(svg.find(">seed 3</text>"), std::string::npos);
  EXPECT_EQ(svg, force_plot_svg({s}));
  s.groups = {0, 1};  // not one per value
  EXPECT_THROW(force_plot_svg({s}), ipress::Error);
  s.groups = {0, 0, 0, 0, 0, -1};
  EXPECT_THROW(force_plot_svg({s}), ipress::Error);
}

}  // namespace
