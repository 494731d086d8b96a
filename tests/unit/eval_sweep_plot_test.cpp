// eval/sweep_plot.h: structure of the SVG (one point and interval bar per condition and panel,
// hollow markers for the other conditions, legend), determinism and bad input.
#include "ipress/eval/sweep_plot.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "ipress/base/error.h"

namespace {

using namespace ipress::eval;

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

TEST(EvalSweepPlot, PointsIntervalsAndLegend) {
  SweepSeries a;
  a.name = "soft-sensor";
  a.points = {{300, 0.5, 0.35, 0.65, 4.0, 3.0, 5.5}, {21, 0.9, 0.8, 0.95, 2.0, 1.5, 2.5}, {150, 0.7, 0.55, 0.8, std::nullopt, std::nullopt, std::nullopt}};
  a.others = {{50, 0.3, 0.2, 0.45, 6.0, 4.0, 8.0}};
  a.others_label = "weaker click detector";
  SweepSeries b;
  b.name = "deep-fusion-embedding";
  b.points = {{50, 0.6, 0.5, 0.7, 2.5, 2.0, 3.0}};
  const std::string svg = sweep_plot_svg({a, b}, "sweep");
  // success panel: 4 + 1 points; W panel: 3 + 1 (one point has no W); legend: 3 markers
  EXPECT_EQ(count(svg, "<circle"), 5u + 4u + 3u) << svg;
  EXPECT_EQ(count(svg, "fill=\"white\" stroke="), 2u + 1u);  // the weaker detector's hollow markers + legend
  EXPECT_NE(svg.find(">soft-sensor, weaker click detector</text>"), std::string::npos);
  EXPECT_NE(svg.find(">300</text>"), std::string::npos);
  EXPECT_EQ(svg, sweep_plot_svg({a, b}, "sweep"));
  EXPECT_THROW(sweep_plot_svg({}, "x"), ipress::Error);
  a.points[0].success = NAN;
  EXPECT_THROW(sweep_plot_svg({a}, "x"), ipress::Error);
}

}  // namespace
