#pragma once
// The report's figure as a self-contained SVG document (no library): one horizontal row per
// series, top to bottom in the given order, each a violin (Gaussian kernel density, Silverman's
// bandwidth, cut one bandwidth beyond the data), a box (quartiles as in base/metrics.h, median
// bar) and the individual values as jittered points, on a shared force axis with ticks; the label
// is written left of its row with the sample size ("n = 12") under it.
// A series without values is drawn as its label and a note. Same input -> same bytes (the jitter
// comes from a fixed-seed ipress::Generator).
#include <string>
#include <vector>

namespace ipress::eval {

struct ForceSeries {
  std::string label;           // e.g. "deep-fusion-embedding  SR 52% [37,67]  W=2.5 N"
  std::vector<double> values;  // peak forces [N], finite
  std::string empty_note = "no successful rollouts";
  /// Optional, one per value: the value's group (e.g. its training seed, 0-based). Grouped points
  /// are drawn in sub-bands of the row, one marker shape per group (circle, square, triangle,
  /// diamond, then again), with a legend of group_names; the violin and box are of all values.
  std::vector<int> groups = {};
  std::vector<std::string> group_names = {};  // legend entries, index = group
};

struct ForcePlotOptions {
  std::string title = "Peak vertical force of successful presses";
  std::string axis_label = "peak Fz [N]";
  int width_px = 960;
  int row_height_px = 70;
};

/// Throws ipress::Error if a value is not finite, there are no series, or groups is neither empty
/// nor one non-negative entry per value.
std::string force_plot_svg(const std::vector<ForceSeries>& series, const ForcePlotOptions& options = {});

/// Gaussian kernel density of `values` at `x` with bandwidth h > 0 (exposed for tests).
double gaussian_kde(const std::vector<double>& values, double h, double x);
/// Silverman's rule 0.9 min(sd, IQR/1.34) n^(-1/5); falls back to sd, then to 5 % of |mean| (or
/// 0.1) when the spread is zero, so it is always > 0. Throws for an empty sample.
double silverman_bandwidth(const std::vector<double>& values);

}  // namespace ipress::eval
