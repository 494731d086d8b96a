#pragma once
// The sweep's figure as a self-contained SVG (no library): two panels side by side over the audio
// latency the policies heard (x, ms): the pooled success rate with its credible interval, and the
// pooled W1 to the expert with its bootstrap interval. One series per policy (points joined in
// latency order) plus, per policy, an optional hollow marker for another condition at one latency
// (the weaker click detector). Same input -> same bytes.
#include <optional>
#include <string>
#include <vector>

namespace ipress::eval {

struct SweepPoint {
  double latency_ms = 0;                    // x: the effective latency
  double success = 0, success_lo = 0, success_hi = 0;  // in [0, 1]
  std::optional<double> w1, w1_lo, w1_hi;  // N; none without successful rollouts
};

struct SweepSeries {
  std::string name;                 // legend
  std::vector<SweepPoint> points;   // the latency sweep (any order; drawn sorted)
  std::vector<SweepPoint> others;   // other conditions, drawn hollow (e.g. the weaker detector)
  std::string others_label;         // legend text for the hollow markers
};

/// Throws ipress::Error for no series or a non-finite value.
std::string sweep_plot_svg(const std::vector<SweepSeries>& series, const std::string& title);

}  // namespace ipress::eval
