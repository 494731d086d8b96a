#include "ipress/eval/force_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "ipress/base/error.h"
#include "ipress/base/metrics.h"
#include "ipress/base/rng.h"

namespace ipress::eval {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// A "nice" tick step (1, 2 or 5 times a power of ten) giving about `target` intervals.
double nice_step(double range, int target) {
  const double raw = range / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1.0 : m < 3.5 ? 2.0 : m < 7.5 ? 5.0 : 10.0) * p;
}

std::string tick_label(double v, double step) {
  char buf[32];
  if (step >= 1.0)
    std::snprintf(buf, sizeof buf, "%.0f", v);
  else
    std::snprintf(buf, sizeof buf, "%.*f", static_cast<int>(std::ceil(-std::log10(step))), v);
  return buf;
}

// A marker of shape `group % 4` (circle, square, triangle, diamond) centred at (x, y).
std::string marker(int group, double x, double y) {
  const double r = 2.6;
  switch (group % 4) {
    case 0:
      return "<circle cx=\"" + fmt(x) + "\" cy=\"" + fmt(y) + "\" r=\"2.3\"/>";
    case 1:
      return "<rect x=\"" + fmt(x - r * 0.85) + "\" y=\"" + fmt(y - r * 0.85) + "\" width=\"" + fmt(1.7 * r) +
             "\" height=\"" + fmt(1.7 * r) + "\"/>";
    case 2:
      return "<path d=\"M " + fmt(x) + " " + fmt(y - 1.2 * r) + " L " + fmt(x + 1.1 * r) + " " + fmt(y + 0.8 * r) + " L " +
             fmt(x - 1.1 * r) + " " + fmt(y + 0.8 * r) + " Z\"/>";
    default:
      return "<path d=\"M " + fmt(x) + " " + fmt(y - 1.3 * r) + " L " + fmt(x + r) + " " + fmt(y) + " L " + fmt(x) + " " +
             fmt(y + 1.3 * r) + " L " + fmt(x - r) + " " + fmt(y) + " Z\"/>";
  }
}

const char* kFill[] = {"#9e9e9e", "#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860", "#da8bc3"};
const char* kStroke[] = {"#424242", "#2a4a7f", "#a0522d", "#2f6b3c", "#8b2e31", "#4f3f8a", "#5e4a3a", "#a0527f"};

}  // namespace

double gaussian_kde(const std::vector<double>& values, double h, double x) {
  if (values.empty()) throw Error("gaussian_kde: empty sample");
  if (!(h > 0.0)) throw Error("gaussian_kde: bandwidth must be > 0");
  double sum = 0.0;
  for (double v : values) {
    const double z = (x - v) / h;
    sum += std::exp(-0.5 * z * z);
  }
  return sum / (static_cast<double>(values.size()) * h * std::sqrt(2.0 * kPi));
}

double silverman_bandwidth(const std::vector<double>& values) {
  const SampleSummary s = summarize(values);
  double var = 0.0;
  for (double v : values) var += (v - s.mean) * (v - s.mean);
  const double sd = values.size() > 1 ? std::sqrt(var / static_cast<double>(values.size() - 1)) : 0.0;
  const double iqr = (s.q3 - s.q1) / 1.34;
  double spread = (iqr > 0.0 && sd > 0.0) ? std::min(sd, iqr) : sd;
  if (!(spread > 0.0)) spread = std::fabs(s.mean) > 0.0 ? 0.05 * std::fabs(s.mean) / 0.9 : 0.1 / 0.9;
  return 0.9 * spread * std::pow(static_cast<double>(values.size()), -0.2);
}

namespace {

// The value axis and the plot's geometry.
struct Layout {
  double axis_lo = 0, axis_hi = 1, step = 1;
  double x0 = 0, x1 = 0, top = 56, rh = 0, plot_bottom = 0;
  int height = 0;
  std::vector<std::string> legend;  // group names, the longest list given
  double X(double v) const { return x0 + (v - axis_lo) / (axis_hi - axis_lo) * (x1 - x0); }
};

// Checks the series and lays the plot out: an axis over every value with room for the violins'
// tails (one bandwidth beyond the data), labels as wide as the longest.
Layout layout(const std::vector<ForceSeries>& series, const ForcePlotOptions& o) {
  if (series.empty()) throw Error("force_plot_svg: no series to draw");
  Layout L;
  double lo = 0.0, hi = 0.0;
  bool any = false;
  size_t longest = 0;
  for (const ForceSeries& s : series) {
    if (!s.groups.empty() && s.groups.size() != s.values.size())
      throw Error("force_plot_svg: series '" + s.label + "' has " + std::to_string(s.groups.size()) + " groups for " +
                  std::to_string(s.values.size()) + " values");
    for (int g : s.groups)
      if (g < 0) throw Error("force_plot_svg: series '" + s.label + "' has a negative group");
    if (s.group_names.size() > L.legend.size()) L.legend = s.group_names;
    longest = std::max(longest, s.label.size());
    for (double v : s.values) {
      if (!std::isfinite(v)) throw Error("force_plot_svg: series '" + s.label + "' has a non-finite value");
      lo = std::min(lo, v);
      hi = any ? std::max(hi, v) : v;
      any = true;
    }
  }
  for (const ForceSeries& s : series)
    if (!s.values.empty()) {
      const double h = silverman_bandwidth(s.values);
      hi = std::max(hi, *std::max_element(s.values.begin(), s.values.end()) + h);
      if (lo < 0.0) lo = std::min(lo, *std::min_element(s.values.begin(), s.values.end()) - h);
    }
  if (!any || hi <= lo) hi = lo + 1.0;
  L.step = nice_step((hi - lo) * 1.08, 8);
  L.axis_lo = std::floor(lo / L.step) * L.step;
  L.axis_hi = std::ceil(hi / L.step) * L.step;
  const int label_w = static_cast<int>(std::clamp<size_t>(longest * 7 + 24, 160, static_cast<size_t>(o.width_px / 2)));
  L.x0 = label_w;
  L.x1 = o.width_px - 30;
  L.rh = o.row_height_px;
  L.plot_bottom = L.top + L.rh * static_cast<double>(series.size());
  L.height = static_cast<int>(L.plot_bottom + 58);
  return L;
}

// The frame: title, legend, row backgrounds, grid and axis.
std::string frame_svg(const Layout& L, size_t rows, const ForcePlotOptions& o) {
  const double x0 = L.x0, x1 = L.x1, top = L.top, rh = L.rh, plot_bottom = L.plot_bottom, step = L.step;
  const double axis_lo = L.axis_lo, axis_hi = L.axis_hi;
  const int height = L.height;
  auto X = [&](double v) { return L.X(v); };
  std::string svg;
  svg += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(o.width_px) + "\" height=\"" +
         std::to_string(height) + "\" viewBox=\"0 0 " + std::to_string(o.width_px) + " " + std::to_string(height) +
         "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n";
  svg += "  <rect x=\"0\" y=\"0\" width=\"" + std::to_string(o.width_px) + "\" height=\"" + std::to_string(height) +
         "\" fill=\"white\"/>\n";
  svg += "  <text x=\"" + fmt(o.width_px / 2.0) + "\" y=\"28\" text-anchor=\"middle\" font-size=\"16\" font-weight=\"bold\">" +
         xml_escape(o.title) + "</text>\n";
  if (!L.legend.empty()) {
    std::string entries = "  <g font-size=\"11\" fill=\"#424242\">\n";
    double lx = x1 - 80.0 * static_cast<double>(L.legend.size());
    for (size_t g = 0; g < L.legend.size(); ++g, lx += 80)
      entries += "    " + marker(static_cast<int>(g), lx, 44) + "<text x=\"" + fmt(lx + 7) + "\" y=\"48\">" +
                 xml_escape(L.legend[g]) + "</text>\n";
    svg += entries + "  </g>\n";
  }
  // Row backgrounds, then the grid and the axis.
  for (size_t r = 0; r < rows; ++r)
    if (r % 2 == 1)
      svg += "  <rect x=\"" + fmt(x0) + "\" y=\"" + fmt(top + rh * r) + "\" width=\"" + fmt(x1 - x0) + "\" height=\"" +
             fmt(rh) + "\" fill=\"#f5f5f5\"/>\n";
  svg += "  <g stroke=\"#dddddd\" stroke-width=\"1\">\n";
  for (double t = axis_lo; t <= axis_hi + 1e-9 * step; t += step)
    svg += "    <line x1=\"" + fmt(X(t)) + "\" y1=\"" + fmt(top) + "\" x2=\"" + fmt(X(t)) + "\" y2=\"" + fmt(plot_bottom) + "\"/>\n";
  svg += "  </g>\n";
  svg += "  <g stroke=\"black\" stroke-width=\"1\" font-size=\"12\" text-anchor=\"middle\">\n";
  svg += "    <line x1=\"" + fmt(x0) + "\" y1=\"" + fmt(plot_bottom) + "\" x2=\"" + fmt(x1) + "\" y2=\"" + fmt(plot_bottom) + "\"/>\n";
  svg += "    <line x1=\"" + fmt(x0) + "\" y1=\"" + fmt(top) + "\" x2=\"" + fmt(x0) + "\" y2=\"" + fmt(plot_bottom) + "\"/>\n";
  for (double t = axis_lo; t <= axis_hi + 1e-9 * step; t += step) {
    svg += "    <line x1=\"" + fmt(X(t)) + "\" y1=\"" + fmt(plot_bottom) + "\" x2=\"" + fmt(X(t)) + "\" y2=\"" +
           fmt(plot_bottom + 5) + "\"/>\n";
    svg += "    <text x=\"" + fmt(X(t)) + "\" y=\"" + fmt(plot_bottom + 19) + "\" stroke=\"none\">" +
           tick_label(std::fabs(t) < 1e-12 ? 0.0 : t, step) + "</text>\n";
  }
  svg += "    <text x=\"" + fmt((x0 + x1) / 2) + "\" y=\"" + fmt(plot_bottom + 42) + "\" stroke=\"none\" font-size=\"13\">" +
         xml_escape(o.axis_label) + "</text>\n";
  svg += "  </g>\n";

  return svg;
}

// One row: label and count, violin, box and the (jittered) points.
std::string row_svg(const ForceSeries& s, size_t r, const Layout& L, Generator& jitter) {
  const double top = L.top, rh = L.rh, axis_lo = L.axis_lo, axis_hi = L.axis_hi, x0 = L.x0;
  auto X = [&](double v) { return L.X(v); };
  std::string svg;
  const double yc = top + rh * (static_cast<double>(r) + 0.5);
  const char* fill = kFill[r % 8];
  const char* stroke = kStroke[r % 8];
  svg += "  <g>\n";
  svg += "    <text x=\"" + fmt(x0 - 10) + "\" y=\"" + fmt(yc + 4) + "\" text-anchor=\"end\" font-size=\"12\" xml:space=\"preserve\">" +
         xml_escape(s.label) + "</text>\n";
  svg += "    <text x=\"" + fmt(x0 - 10) + "\" y=\"" + fmt(yc + 18) +
         "\" text-anchor=\"end\" font-size=\"10\" fill=\"#757575\">n = " + std::to_string(s.values.size()) + "</text>\n";
  if (s.values.empty()) {
    svg += "    <text x=\"" + fmt(x0 + 12) + "\" y=\"" + fmt(yc + 4) + "\" font-size=\"12\" font-style=\"italic\" fill=\"#757575\">" +
           xml_escape(s.empty_note) + "</text>\n  </g>\n";
    return svg;
  }
  const SampleSummary sum = summarize(s.values);
  const double h = silverman_bandwidth(s.values);
  // Violin: density on a grid from min - h to max + h, its maximum scaled to 42 % of the row.
  const int grid = 96;
  const double a = std::max(axis_lo, sum.min - h), b = std::min(axis_hi, sum.max + h);
  std::vector<double> xs(grid), ds(grid);
  double dmax = 0.0;
  for (int k = 0; k < grid; ++k) {
    xs[k] = a + (b - a) * k / (grid - 1);
    ds[k] = gaussian_kde(s.values, h, xs[k]);
    dmax = std::max(dmax, ds[k]);
  }
  const double half = 0.42 * rh;
  std::string path = "M " + fmt(X(xs[0])) + " " + fmt(yc);
  for (int k = 0; k < grid; ++k) path += " L " + fmt(X(xs[k])) + " " + fmt(yc - half * ds[k] / dmax);
  for (int k = grid - 1; k >= 0; --k) path += " L " + fmt(X(xs[k])) + " " + fmt(yc + half * ds[k] / dmax);
  path += " Z";
  svg += std::string("    <path d=\"") + path + "\" fill=\"" + fill + "\" fill-opacity=\"0.35\" stroke=\"" + stroke +
         "\" stroke-width=\"1\"/>\n";
  // Box: whiskers min..max, quartile box, median bar.
  const double bh = 0.16 * rh;
  svg += std::string("    <line x1=\"") + fmt(X(sum.min)) + "\" y1=\"" + fmt(yc) + "\" x2=\"" + fmt(X(sum.max)) + "\" y2=\"" +
         fmt(yc) + "\" stroke=\"" + stroke + "\" stroke-width=\"1\"/>\n";
  svg += std::string("    <rect x=\"") + fmt(X(sum.q1)) + "\" y=\"" + fmt(yc - bh / 2) + "\" width=\"" +
         fmt(std::max(1.0, X(sum.q3) - X(sum.q1))) + "\" height=\"" + fmt(bh) + "\" fill=\"white\" fill-opacity=\"0.8\" stroke=\"" +
         stroke + "\" stroke-width=\"1.2\"/>\n";
  svg += std::string("    <line x1=\"") + fmt(X(sum.median)) + "\" y1=\"" + fmt(yc - bh / 2 - 2) + "\" x2=\"" +
         fmt(X(sum.median)) + "\" y2=\"" + fmt(yc + bh / 2 + 2) + "\" stroke=\"" + stroke + "\" stroke-width=\"2.5\"/>\n";
  // Points, jittered vertically within the violin's extent.
  svg += std::string("    <g fill=\"") + stroke + "\" fill-opacity=\"0.65\">\n";
  int bands = 1;
  for (int g : s.groups) bands = std::max(bands, g + 1);
  for (size_t i = 0; i < s.values.size(); ++i) {
    const double u = jitter.uniform() - 0.5;
    if (s.groups.empty()) {
      svg += "      <circle cx=\"" + fmt(X(s.values[i])) + "\" cy=\"" + fmt(yc + u * 0.5 * rh) + "\" r=\"2.3\"/>\n";
      continue;
    }
    // each group in its own horizontal band of the row's middle 60 %, jittered within it
    const int g = s.groups[i];
    const double band = 0.6 * rh / bands;
    svg += "      " + marker(g, X(s.values[i]), yc - 0.3 * rh + band * (g + 0.5) + u * 0.8 * band) + "\n";
  }
  svg += "    </g>\n  </g>\n";
  return svg;
}

}  // namespace

std::string force_plot_svg(const std::vector<ForceSeries>& series, const ForcePlotOptions& o) {
  const Layout L = layout(series, o);
  std::string svg = frame_svg(L, series.size(), o);
  Generator jitter(0x1f0ce5);
  for (size_t r = 0; r < series.size(); ++r) svg += row_svg(series[r], r, L, jitter);
  svg += "</svg>\n";
  return svg;
}

}  // namespace ipress::eval
