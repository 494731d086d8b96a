#include "ipress/eval/sweep_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ipress/base/error.h"

namespace ipress::eval {
namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

std::string esc(const std::string& s) {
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

double nice_step(double range, int target) {
  const double raw = std::max(range, 1e-9) / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double m = raw / p;
  return (m < 1.5 ? 1.0 : m < 3.5 ? 2.0 : m < 7.5 ? 5.0 : 10.0) * p;
}

const char* kColour[] = {"#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860"};

struct Panel {
  double x0, x1, y0, y1;        // pixel box (y0 top)
  double lo, hi, vlo, vhi;      // data ranges: x (latency), y (value)
  double X(double v) const { return x0 + (v - lo) / (hi - lo) * (x1 - x0); }
  double Y(double v) const { return y1 - (v - vlo) / (vhi - vlo) * (y1 - y0); }
};

std::string axes(const Panel& p, const std::string& ylabel, double ystep, bool percent) {
  std::string s = "  <g font-size=\"11\" stroke=\"black\" stroke-width=\"1\">\n";
  s += "    <line x1=\"" + fmt(p.x0) + "\" y1=\"" + fmt(p.y1) + "\" x2=\"" + fmt(p.x1) + "\" y2=\"" + fmt(p.y1) + "\"/>\n";
  s += "    <line x1=\"" + fmt(p.x0) + "\" y1=\"" + fmt(p.y0) + "\" x2=\"" + fmt(p.x0) + "\" y2=\"" + fmt(p.y1) + "\"/>\n";
  const double xstep = nice_step(p.hi - p.lo, 6);
  for (double t = std::ceil(p.lo / xstep) * xstep; t <= p.hi + 1e-9; t += xstep)
    s += "    <line x1=\"" + fmt(p.X(t)) + "\" y1=\"" + fmt(p.y1) + "\" x2=\"" + fmt(p.X(t)) + "\" y2=\"" + fmt(p.y1 + 4) +
         "\"/><text x=\"" + fmt(p.X(t)) + "\" y=\"" + fmt(p.y1 + 16) + "\" text-anchor=\"middle\" stroke=\"none\">" +
         std::to_string(static_cast<int>(std::lround(t))) + "</text>\n";
  for (double t = p.vlo; t <= p.vhi + 1e-9; t += ystep) {
    char label[32];
    if (percent) std::snprintf(label, sizeof label, "%.0f%%", 100 * t);
    else std::snprintf(label, sizeof label, ystep >= 1 ? "%.0f" : "%.1f", t);
    s += "    <line x1=\"" + fmt(p.x0 - 4) + "\" y1=\"" + fmt(p.Y(t)) + "\" x2=\"" + fmt(p.x0) + "\" y2=\"" + fmt(p.Y(t)) +
         "\"/><line x1=\"" + fmt(p.x0) + "\" y1=\"" + fmt(p.Y(t)) + "\" x2=\"" + fmt(p.x1) + "\" y2=\"" + fmt(p.Y(t)) +
         "\" stroke=\"#e0e0e0\"/><text x=\"" + fmt(p.x0 - 7) + "\" y=\"" + fmt(p.Y(t) + 4) +
         "\" text-anchor=\"end\" stroke=\"none\">" + label + "</text>\n";
  }
  s += "    <text x=\"" + fmt((p.x0 + p.x1) / 2) + "\" y=\"" + fmt(p.y1 + 34) +
       "\" text-anchor=\"middle\" stroke=\"none\" font-size=\"12\">audio latency the policy heard [ms]</text>\n";
  s += "    <text x=\"" + fmt((p.x0 + p.x1) / 2) + "\" y=\"" + fmt(p.y0 - 10) +
       "\" text-anchor=\"middle\" stroke=\"none\" font-size=\"13\" font-weight=\"bold\">" + esc(ylabel) + "</text>\n";
  return s + "  </g>\n";
}

// A point with its interval bar; hollow for the other conditions.
std::string point(const Panel& p, double x, double v, double lo, double hi, const char* colour, bool hollow) {
  std::string s = "    <line x1=\"" + fmt(p.X(x)) + "\" y1=\"" + fmt(p.Y(lo)) + "\" x2=\"" + fmt(p.X(x)) + "\" y2=\"" +
                  fmt(p.Y(hi)) + "\" stroke=\"" + colour + "\" stroke-width=\"1.5\"/>\n";
  s += "    <circle cx=\"" + fmt(p.X(x)) + "\" cy=\"" + fmt(p.Y(v)) + "\" r=\"4\" fill=\"" + (hollow ? "white" : colour) +
       "\" stroke=\"" + colour + "\" stroke-width=\"1.5\"/>\n";
  return s;
}

}  // namespace

std::string sweep_plot_svg(const std::vector<SweepSeries>& series, const std::string& title) {
  if (series.empty()) throw Error("sweep_plot_svg: no series to draw");
  double lo = 0, hi = 0, whi = 0;
  bool any = false;
  for (const SweepSeries& s : series)
    for (const auto* pts : {&s.points, &s.others})
      for (const SweepPoint& q : *pts) {
        for (double v : {q.latency_ms, q.success, q.success_lo, q.success_hi})
          if (!std::isfinite(v)) throw Error("sweep_plot_svg: series '" + s.name + "' has a non-finite value");
        hi = any ? std::max(hi, q.latency_ms) : q.latency_ms;
        lo = any ? std::min(lo, q.latency_ms) : q.latency_ms;
        any = true;
        for (const auto& w : {q.w1, q.w1_lo, q.w1_hi})
          if (w) {
            if (!std::isfinite(*w)) throw Error("sweep_plot_svg: series '" + s.name + "' has a non-finite W");
            whi = std::max(whi, *w);
          }
      }
  const double xstep = nice_step(std::max(hi - lo, 1.0), 6);
  lo = std::min(0.0, std::floor(lo / xstep) * xstep);
  hi = std::max(lo + xstep, std::ceil(hi / xstep) * xstep);
  const double wstep = nice_step(std::max(whi, 1.0), 5);
  const double wtop = std::ceil(std::max(whi, 1.0) / wstep) * wstep;
  const int width = 960, height = 420;
  const Panel left{70, 450, 70, 340, lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo), 0, 1};
  const Panel right{560, 940, 70, 340, left.lo, left.hi, 0, wtop};
  std::string svg = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + std::to_string(width) + "\" height=\"" +
         std::to_string(height) + "\" viewBox=\"0 0 " + std::to_string(width) + " " + std::to_string(height) +
         "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">\n";
  svg += "  <rect x=\"0\" y=\"0\" width=\"" + std::to_string(width) + "\" height=\"" + std::to_string(height) +
         "\" fill=\"white\"/>\n";
  svg += "  <text x=\"480\" y=\"26\" text-anchor=\"middle\" font-size=\"15\" font-weight=\"bold\">" + esc(title) + "</text>\n";
  svg += axes(left, "success rate (pooled over seeds, 95 % credible interval)", 0.2, true);
  svg += axes(right, "W to the expert's peak force [N] (95 % bootstrap interval)", wstep, false);
  double legend_x = 70;
  for (size_t k = 0; k < series.size(); ++k) {
    const SweepSeries& s = series[k];
    const char* c = kColour[k % 6];
    std::vector<SweepPoint> pts = s.points;
    std::sort(pts.begin(), pts.end(), [](const SweepPoint& a, const SweepPoint& b) { return a.latency_ms < b.latency_ms; });
    svg += "  <g>\n";
    std::string line_sr, line_w;
    for (const SweepPoint& q : pts) {
      line_sr += (line_sr.empty() ? "M " : " L ") + fmt(left.X(q.latency_ms)) + " " + fmt(left.Y(q.success));
      if (q.w1) line_w += (line_w.empty() ? "M " : " L ") + fmt(right.X(q.latency_ms)) + " " + fmt(right.Y(*q.w1));
    }
    if (!line_sr.empty()) svg += "    <path d=\"" + line_sr + "\" fill=\"none\" stroke=\"" + c + "\" stroke-width=\"1.5\"/>\n";
    if (!line_w.empty()) svg += "    <path d=\"" + line_w + "\" fill=\"none\" stroke=\"" + c + "\" stroke-width=\"1.5\"/>\n";
    for (const std::vector<SweepPoint>* set : {static_cast<const std::vector<SweepPoint>*>(&pts), &s.others})
      for (const SweepPoint& q : *set) {
        const bool hollow = set == &s.others;
        svg += point(left, q.latency_ms, q.success, q.success_lo, q.success_hi, c, hollow);
        if (q.w1) svg += point(right, q.latency_ms, *q.w1, q.w1_lo.value_or(*q.w1), q.w1_hi.value_or(*q.w1), c, hollow);
      }
    svg += "    <circle cx=\"" + fmt(legend_x) + "\" cy=\"392\" r=\"4\" fill=\"" + c + "\"/><text x=\"" + fmt(legend_x + 8) +
           "\" y=\"396\" font-size=\"11\">" + esc(s.name) + "</text>\n";
    legend_x += 8 + 7.0 * static_cast<double>(s.name.size()) + 24;
    if (!s.others.empty()) {
      svg += "    <circle cx=\"" + fmt(legend_x) + "\" cy=\"392\" r=\"4\" fill=\"white\" stroke=\"" + c +
             "\" stroke-width=\"1.5\"/><text x=\"" + fmt(legend_x + 8) + "\" y=\"396\" font-size=\"11\">" +
             esc(s.name + ", " + s.others_label) + "</text>\n";
      legend_x += 8 + 7.0 * static_cast<double>(s.name.size() + s.others_label.size() + 2) + 24;
    }
    svg += "  </g>\n";
  }
  return svg + "</svg>\n";
}

}  // namespace ipress::eval
